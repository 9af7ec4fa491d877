"""Rule paper_tables: Table 1 (brachioradialis sEMG reduction per task and arm, CSV and
LaTeX) and every number the paper reports beside this project's."""

import pandas as pd

from exoadapt.analysis.paper_tables import paper_comparison, semg_latex, semg_table
from exoadapt.catalogue import read_catalogue
from exoadapt.io import atomic_path, atomic_write_text
from exoadapt.runtime import run_rule
from exoadapt.subjects.physiology import PHYSIOLOGY_COLUMNS


def _write_csv(frame: pd.DataFrame, path: str) -> None:
    with atomic_path(path) as temporary:
        frame.to_csv(temporary, index=False)


def main(smk, log):
    study = pd.read_csv(smk.input.study)
    per_task = pd.read_csv(smk.input.per_task)
    physiology = (
        pd.read_csv(smk.input.physiology)
        if smk.input.physiology
        else pd.DataFrame(columns=PHYSIOLOGY_COLUMNS)
    )
    semg = semg_table(physiology)
    _write_csv(semg, smk.output.semg_csv)
    catalogue = read_catalogue(smk.input.tasks, smk.input.cohort)
    names = {t.evaluation.index: t.name for t in catalogue.tasks if t.evaluation is not None}
    simulated = bool(semg["simulated"].all()) if len(semg) else False
    caption = (
        "Brachioradialis sEMG reduction with assistance (Table 1): mean over subjects "
        "± 95 % CI half-width, paired t-test p, the paper's value"
        + ("; simulated (digital twin)" if simulated else "")
    )
    atomic_write_text(smk.output.semg_tex, semg_latex(semg, caption=caption, task_labels=names))
    comparison = paper_comparison(study, per_task, semg, physiology)
    _write_csv(comparison, smk.output.comparison)
    log.info("%d numbers of the paper compared", len(comparison))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
