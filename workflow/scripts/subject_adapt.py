"""Rule subject_adapt: the meta-learned model adapted on the demonstration, per arm."""

from pathlib import Path

from exoadapt.io import atomic_write_json
from exoadapt.runtime import run_rule
from exoadapt.subjects.adaptation import adapt_to_demonstration
from exoadapt.subjects.protocol import read_unit
from exoadapt.subjects.sessions import DEMO_TABLE


def main(smk, log):
    unit = read_unit(
        smk.input.profile, smk.input.tasks, smk.input.cohort, smk.wildcards.task, smk.params.seed
    )
    out = Path(smk.output[0])
    out.mkdir(parents=True, exist_ok=True)
    reports = []
    for arm in unit.arms:
        report = adapt_to_demonstration(
            Path(smk.input.model),
            Path(smk.input.manifest).parent,
            Path(smk.input.demo) / DEMO_TABLE,
            arm,
            out / f"{arm}.pt",
            out / f"{arm}_features.npz",
        )
        log.info("%s arm: %d steps on %d samples", arm, report["steps"], report["demo_samples"])
        reports.append(report)
    atomic_write_json(out / "adaptation.json", {"arms": reports})


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
