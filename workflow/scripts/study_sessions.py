"""Rule study_sessions: every subject's task summaries in one table, and per task."""

import json
from pathlib import Path

from exoadapt.io import atomic_path, atomic_write_json
from exoadapt.runtime import run_rule
from exoadapt.subjects.summary import per_task, study_table


def main(smk, log):
    summaries = [json.loads(Path(path).read_text()) for path in smk.input]
    table = study_table(summaries)
    tasks = per_task(table)
    with atomic_path(smk.output.table) as temporary:
        table.to_csv(temporary, index=False)
    with atomic_path(smk.output.per_task) as temporary:
        tasks.to_csv(temporary, index=False)
    atomic_write_json(
        smk.output.study,
        {
            "simulated": bool(table["simulated"].all()),
            "rms_tracking_error_rad": float(table["rms_tracking_error_rad"].mean()),
            "per_task": tasks.to_dict(orient="records"),
        },
    )
    for row in tasks.itertuples():
        log.info(
            "task %s %s: %.4f rad, effort %+.1f %%",
            row.task_index,
            row.task,
            row.rms_tracking_error_rad,
            row.effort_change_pct,
        )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
