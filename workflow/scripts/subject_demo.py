"""Rule subject_demo: the unpowered demonstration of one subject's task, every arm used."""

from pathlib import Path

from exoadapt.runtime import run_rule
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, read_rule_unit
from exoadapt.subjects.sessions import import_demonstration, run_demonstration
from exoadapt.twin.parameters import read_twin


def main(smk, log):
    unit = read_rule_unit(smk)
    hardware = HardwareSetup.from_config(smk.params.hardware, Path.cwd())
    protocol = SessionProtocol.from_config(smk.params.protocol)
    out = Path(smk.output[0])
    if smk.params.recorded:  # a real demonstration, recorded on a rig
        replies = import_demonstration(
            unit, Path(smk.params.recorded), out, hardware, smk.params.rate_hz
        )
        for arm, table in replies.items():
            log.info("%s arm: %d replies decoded from the recording", arm, len(table))
        return
    twin = read_twin(smk.input.twin)
    raw = hardware.raw_unit(unit.person.id, unit.task.id)  # a rig's: recorded there first
    outcomes = run_demonstration(unit, out, protocol, hardware, smk.params.rate_hz, twin, raw=raw)
    for arm, outcome in outcomes.items():
        log.info(
            "%s arm: %d cycles, %s", arm, outcome.summary["cycles"], outcome.summary["stop_reason"]
        )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
