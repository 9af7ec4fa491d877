"""Rule subject_summary: tracking error per trial and the wearer's effort, one task."""

from pathlib import Path

from exoadapt.io import atomic_write_json
from exoadapt.runtime import run_rule
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, read_unit
from exoadapt.subjects.summary import unit_summary


def main(smk, log):
    unit = read_unit(
        smk.input.profile, smk.input.tasks, smk.input.cohort, smk.wildcards.task, smk.params.seed
    )
    hardware = HardwareSetup.from_config(smk.params.hardware, Path.cwd())
    protocol = SessionProtocol.from_config(smk.params.protocol)
    unassisted = Path(smk.input.unassisted[0]) if smk.input.unassisted else None
    simulated = hardware.simulated and not smk.params.recorded
    summary = unit_summary(unit, Path(smk.input.trials), unassisted, protocol, simulated)
    atomic_write_json(smk.output[0], summary)
    log.info(
        "%s %s: RMS tracking error %.4f rad",
        unit.person.id,
        unit.task.id,
        summary["rms_tracking_error_rad"],
    )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
