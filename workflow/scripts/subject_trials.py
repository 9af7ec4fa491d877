"""Rule subject_trials: the familiarisation and assisted trials, per arm."""

from pathlib import Path

from exoadapt.runtime import run_rule
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, read_rule_unit
from exoadapt.subjects.sessions import import_trials, run_trials
from exoadapt.twin.parameters import read_twin


def main(smk, log):
    unit = read_rule_unit(smk)
    hardware = HardwareSetup.from_config(smk.params.hardware, Path.cwd())
    protocol = SessionProtocol.from_config(smk.params.protocol)
    if smk.params.recorded:  # real trials, recorded on a rig
        folders = import_trials(
            unit, Path(smk.params.recorded), Path(smk.output[0]), protocol, hardware
        )
        log.info("decoded %d recorded trials", sum(len(f) for f in folders.values()))
        return
    models = {arm: Path(smk.input.adapted[0]) / f"{arm}.pt" for arm in unit.arms}
    dataset = Path(smk.input.manifest).parent
    twin = read_twin(smk.input.twin)
    raw = hardware.raw_unit(unit.person.id, unit.task.id)  # a rig's: recorded there first
    outcomes = run_trials(
        unit, Path(smk.output[0]), protocol, hardware, models, dataset, twin, raw=raw
    )
    for arm, trials in outcomes.items():
        for outcome in trials:
            how = f"imported from {outcome.imported}" if outcome.imported else "run"
            log.info(
                "%s %s: %s (%s)", arm, outcome.folder.name, outcome.summary["stop_reason"], how
            )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
