"""Rule subject_physiology: sEMG (and, for the twin, metabolic power), each assisted trial
against its unassisted pair; the twin's from its muscles, a recorded unit's from its files."""

from pathlib import Path

from exoadapt.runtime import run_rule
from exoadapt.subjects.physiology import unit_physiology
from exoadapt.subjects.protocol import SessionProtocol, read_unit
from exoadapt.subjects.recorded_physiology import recorded_semg


def main(smk, log):
    unit = read_unit(
        smk.input.profile, smk.input.tasks, smk.input.cohort, smk.wildcards.task, smk.params.seed
    )
    protocol = SessionProtocol.from_config(smk.params.protocol)
    out = Path(smk.output[0])
    if smk.params.recorded:
        log.info(
            "%s %s: recorded sEMG, channel %s", unit.person.id, unit.task.id, smk.params.emg_channel
        )
        summary = recorded_semg(
            Path(smk.params.recorded),
            unit.person.id,
            unit.task.id,
            unit.task.evaluation.index if unit.task.evaluation else None,
            unit.arms,
            protocol.scored_labels(),
            smk.params.emg_channel,
            out,
        )
    else:
        log.info(
            "%s %s: static optimisation on MyoArm, simulated sEMG", unit.person.id, unit.task.id
        )
        summary = unit_physiology(
            unit,
            protocol,
            Path(smk.input.trials[0]),
            Path(smk.input.unassisted[0]),
            out,
            demo_dir=Path(smk.input.demo[0]),
        )
    for arm, values in summary["per_arm"].items():
        for measure, value in values["measures"].items():
            log.info(
                "%s arm, %s: %.4g -> %.4g (reduction %.1f %%)",
                arm,
                measure,
                value["unassisted"],
                value["assisted"],
                value["reduction_pct"],
            )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
