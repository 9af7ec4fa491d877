"""Rule study_physiology: the physiology table over every simulated subject and task."""

from pathlib import Path

from exoadapt.io import atomic_path
from exoadapt.runtime import run_rule
from exoadapt.subjects.physiology import SUMMARY_FILE, physiology_rows
from exoadapt.subjects.sessions import read_json


def main(smk, log):
    summaries = [read_json(Path(folder) / SUMMARY_FILE) for folder in smk.input]
    table = physiology_rows(summaries)
    with atomic_path(smk.output[0]) as temporary:
        table.to_csv(temporary, index=False)
    log.info("%d rows from %d units", len(table), len(summaries))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
