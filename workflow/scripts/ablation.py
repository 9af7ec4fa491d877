"""Rule ablation: the six conditions in one table and one figure."""

from pathlib import Path

from exoadapt.analysis.style import SIMULATED_NOTE, save_figure
from exoadapt.io import atomic_path
from exoadapt.runtime import run_rule
from exoadapt.subjects.ablation import ablation_figure, ablation_tables, read_rows
from exoadapt.subjects.conditions import ABLATION_ORDER
from exoadapt.subjects.physiology import SUMMARY_FILE
from exoadapt.subjects.sessions import read_json


def main(smk, log):
    study = [
        (Path(summary), Path(physiology) / SUMMARY_FILE)
        for summary, physiology in zip(smk.input.summaries, smk.input.physiology, strict=True)
    ]
    ablations = [(Path(folder).name, Path(folder)) for folder in smk.input.ablations]
    rows = read_rows(study, ablations, read_json)
    table = ablation_tables(rows, ABLATION_ORDER)
    with atomic_path(smk.output.units) as temporary:
        rows.to_csv(temporary, index=False)
    with atomic_path(smk.output.table) as temporary:
        table.to_csv(temporary, index=False)
    figure = ablation_figure(table, SIMULATED_NOTE)
    save_figure(figure, [smk.output.figure_pdf, smk.output.figure_png], smk.params.dpi)
    for row in table[table["measure"] == "human_rms_torque_nm"].itertuples():
        log.info(
            "%s units, %s: %.3f N m [%.3f, %.3f]",
            row.units_set, row.condition, row.mean, row.ci_low, row.ci_high,
        )  # fmt: skip


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
