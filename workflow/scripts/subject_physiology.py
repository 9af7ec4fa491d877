"""Rule subject_physiology: the twin's sEMG and metabolic power, assisted vs unassisted."""

from pathlib import Path

from exoadapt.runtime import run_rule
from exoadapt.subjects.physiology import unit_physiology
from exoadapt.subjects.protocol import SessionProtocol, read_unit


def main(smk, log):
    unit = read_unit(
        smk.input.profile, smk.input.tasks, smk.input.cohort, smk.wildcards.task, smk.params.seed
    )
    protocol = SessionProtocol.from_config(smk.params.protocol)
    log.info("%s %s: static optimisation on MyoArm, simulated sEMG", unit.person.id, unit.task.id)
    summary = unit_physiology(
        unit,
        protocol,
        Path(smk.input.trials),
        Path(smk.input.unassisted),
        Path(smk.output[0]),
        demo_dir=Path(smk.input.demo),
    )
    for arm, values in summary["per_arm"].items():
        measures = values["measures"]
        log.info(
            "%s arm: BRD sEMG reduction %.1f %%, elbow-muscle metabolic power %.1f -> %.1f W",
            arm,
            measures["semg_BRD"]["reduction_pct"],
            measures["metabolic_elbow_muscles"]["unassisted"],
            measures["metabolic_elbow_muscles"]["assisted"],
        )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
