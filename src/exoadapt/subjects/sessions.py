"""A subject's sessions on one task, through the hardware runner
(``exoadapt.control.runner.run_session``): the unpowered demonstration, the powered trials,
and (on the twin) the unassisted baseline.

On the twin (``hardware.interface: virtual``) every session puts the simulated wearer
(``exoadapt.twin.wearer``) into the emulator's plant, built from ``config/twin.yaml``
(``exoadapt.twin.parameters``: the cuffs, the axis misalignment, the shoulder's motion,
the gear's play and friction), with a new performance of the task for each session and
the wearer's expectation of the device carried from trial to trial.
On a real rig the same sessions run against the motors, the wearer being the subject;
nothing is simulated and no human torque is recorded.

Each session folder holds the runner's ``telemetry/``, ``can.log`` and ``summary.json``;
on the twin also ``human.parquet`` (the wearer's torque and intent per physics step).

On a rig (and on the twin with ``hardware.raw_sessions_on_twin``) a session is recorded
first into the append-only raw folder (``raw``: ``{arm}/{label}/`` of the unit's folder
under ``hardware.raw_sessions``) and then copied into the rule's output. Snakemake deletes
a failed job's outputs, never this folder: a trial recorded before a later one failed
stays, and the rerun imports it instead of repeating it on the person. A session that
stops early there (a safety stop, the e-stop) fails the job once it is recorded: the
operator checks the rig and the wearer before anything else runs. A session already there
is imported when it ran to its end; any other attempt (stopped early, cut by a crash) is
moved aside as ``{label}.attempt-{n}``, never deleted, and the session runs again.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from exoadapt.control.controller import LoadModel
from exoadapt.control.device import Device
from exoadapt.control.emulator import MotorEmulator
from exoadapt.control.plant import ElbowPlant
from exoadapt.control.runner import SessionPaths, SessionRequest, run_session
from exoadapt.control.session import END_OF_SESSION
from exoadapt.control.telemetry import read_telemetry
from exoadapt.errors import InputError
from exoadapt.io import atomic_path, atomic_write_json
from exoadapt.motion.synthetic import clip_seed
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, StudyUnit, controller_load
from exoadapt.subjects.recorded import (
    elbow_table_on_grid,
    import_session,
    recorded_demonstration,
    recording,
)
from exoadapt.twin.parameters import TwinParameters
from exoadapt.twin.wearer import (
    Adaptation,
    AssistanceModel,
    HumanControl,
    IntendedMotion,
    LimbDynamics,
    Wearer,
    configure_device,
    configure_plant,
    intended_motion,
    limb_setup,
    recorded_intended_motion,
)

log = logging.getLogger(__name__)

HUMAN_FILE = "human.parquet"
ASSISTANCE_FILE = "assistance.json"  # the wearer's internal model after each trial (twin)
DEMO_TABLE = "elbow.parquet"  # the demonstration as an elbow table, both arms' columns
# The twin wearer's expectation after a trial, in the trial's raw folder: a rerun that
# imports the trial carries it on to the next.
ASSISTANCE_AFTER = "assistance_after.json"


@dataclass(frozen=True)
class SessionOutcome:
    folder: Path
    summary: dict
    human: pd.DataFrame | None  # the twin's wearer, per physics step
    imported: Path | None = None  # the raw folder it was imported from, not run this time


# --- The append-only raw folder ----------------------------------------------------------
def recorded_before(raw: Path) -> dict | None:
    """The summary of the session already recorded in ``raw`` when it ran to its end;
    None: it must run (again)."""
    path = SessionPaths(raw).summary
    if not path.is_file():
        return None
    summary = read_json(path)
    return summary if summary.get("stop_reason") == END_OF_SESSION else None


def set_aside(raw: Path) -> Path | None:
    """Move an earlier, incomplete attempt at the session in ``raw`` out of its way, as
    ``{name}.attempt-{n}`` (never deleted); the new name, or None when there was none."""
    if not raw.exists():
        return None
    n = 1
    while (aside := raw.with_name(f"{raw.name}.attempt-{n}")).exists():
        n += 1
    raw.rename(aside)
    log.warning("%s: an earlier attempt at this session is kept as %s", raw, aside.name)
    return aside


def import_raw(raw: Path, out: Path) -> None:
    """Copy the session recorded in ``raw`` into ``out`` (whole or not at all)."""
    staging = out.with_name(f".{out.name}.importing")
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(raw, staging)
    staging.rename(out)


def exo_link(twin: TwinParameters) -> tuple[float, float]:
    """(mass kg, first moment kg m) of the exoskeleton's link about its hinge."""
    mass = twin.si("device", "link_mass")
    return mass, mass * twin.si("device", "link_com")


def twin_plant(unit: StudyUnit, device: Device, twin: TwinParameters) -> ElbowPlant:
    """The plant of one of the subject's sessions: their arm and load, the device's parts
    and the coupling of ``twin`` (the cuffs scaled to the subject's forearm)."""
    coupling = twin.cuff_coupling(unit.segments["forearm"].length_m)
    plant = ElbowPlant(armature_kg_m2=device.reflected_inertia_kg_m2, coupling=coupling)
    configure_plant(plant, limb_setup(unit.segments, unit.task, unit.person))
    configure_device(plant, twin)
    return plant


def twin_controller_load(
    unit: StudyUnit, arm: str, device: Device, support: str, twin: TwinParameters
) -> LoadModel:
    """The controller's nominal g_hat for one arm: the subject's profile and the device's
    link of ``twin``, its estimate of the load as wrong as ``twin`` says."""
    link_mass, link_moment = exo_link(twin)
    scale = twin.si("controller_model", "load_estimate_scale")
    return controller_load(
        unit.gravity[arm], link_moment, link_mass, device, support, estimate_scale=scale
    )


def put_wearer_on(plant: ElbowPlant, wearer: Wearer, twin: TwinParameters) -> None:
    """The wearer's arm in the plant at its motion's start: the shoulder's motion, the
    wearer's own dynamics, and what it feels at the cuff."""
    intent = wearer.intent
    if twin.model.shoulder_motion == "task":
        plant.set_shoulder_motion(intent.shoulder_at)
    plant.reset(float(intent.q[0]))
    wearer.dynamics = LimbDynamics.of(plant)
    wearer.feel = plant.interaction_torque_nm


def _channel(unit: StudyUnit, arm: str, label: str, hardware: HardwareSetup) -> str:
    if hardware.simulated:  # a virtual bus per session: parallel jobs never meet
        return f"twin-{unit.person.id}-{unit.task.id}-{arm}-{label}"
    return hardware.channel


def _run(
    unit: StudyUnit,
    arm: str,
    label: str,
    out: Path,
    protocol: SessionProtocol,
    hardware: HardwareSetup,
    *,
    model: Path | None,
    dataset: Path | None,
    wearer: Wearer | None,
    twin: TwinParameters | None,
    load: LoadModel | None,
    unpowered: bool,
    raw: Path | None = None,
) -> SessionOutcome:
    """One session into ``out``; with ``raw``, recorded there first (or imported from
    there when it was recorded before: the module's docstring)."""
    if raw is not None:
        before = recorded_before(raw)
        if before is not None:
            log.info("%s: recorded before; imported, not run again", raw)
            import_raw(raw, out)
            return SessionOutcome(out, before, None, imported=raw)
        set_aside(raw)
    target = raw or out
    device = hardware.device(arm)
    intent = wearer.intent if wearer is not None else None
    request = SessionRequest(
        subject=unit.person.id,
        task=unit.task.id,
        out=target,
        model=model if protocol.predictor == "network" or unpowered else None,
        baseline=None if protocol.predictor == "network" or unpowered else protocol.predictor,
        dataset=dataset or Path("results/dataset"),
        arm=arm,
        interface=hardware.interface,
        channel=_channel(unit, arm, label, hardware),
        duration_s=intent.duration_s if intent is not None else protocol.trial_duration_s,
        rate_hz=protocol.rate_hz,
        kp=protocol.kp,
        kd=protocol.kd,
        firmware=hardware.firmware,
        device_file=hardware.device_file,
        timing=protocol.timing if hardware.simulated else "real",
        unpowered=unpowered,
        horizon_steps=protocol.horizon_steps,
        reference=protocol.reference,
        thermal_state=hardware.thermal_state,
    )
    factory = None
    if wearer is not None:
        assert twin is not None

        def factory(drive: Device, channel: str) -> MotorEmulator:
            return MotorEmulator.virtual(
                drive,
                channel,
                plant=twin_plant(unit, drive, twin),
                friction=twin.friction(),
                backlash=twin.backlash(),
            )

    def put_wearer_in(emulator: MotorEmulator) -> None:
        assert wearer is not None and twin is not None
        put_wearer_on(emulator.plant, wearer, twin)
        emulator.set_human_torque(wearer)

    summary = run_session(
        request,
        emulator_setup=put_wearer_in if wearer is not None else None,
        device=device,
        load=load,
        emulator_factory=factory,
    )
    human = wearer.record() if wearer is not None else None
    if human is not None:
        with atomic_path(target / HUMAN_FILE) as temporary:
            human.to_parquet(temporary, index=False)
    if not summary["stopped_cleanly"]:  # recorded, and then the job must fail loudly
        raise RuntimeError(
            f"{target}: the stop could not send the exit frame ({summary['stop_failure']}): "
            "the motor may still be in motor mode; cut its power with the hardware e-stop"
        )
    if raw is not None:
        if wearer is not None:  # carried to the next trial, also by a rerun that imports this
            atomic_write_json(target / ASSISTANCE_AFTER, _assistance_document(wearer.assistance))
        if summary["stop_reason"] != END_OF_SESSION:
            raise RuntimeError(
                f"{raw}: the session stopped early ({summary['stop_reason']}: "
                f"{summary['stop_message']}); it is kept there. Check the rig and the wearer, "
                "then rerun: the sessions recorded so far are imported, this one runs again"
            )
        import_raw(raw, out)
    return SessionOutcome(out, summary, human)


def _wearer(
    unit: StudyUnit,
    arm: str,
    label: str,
    protocol: SessionProtocol,
    assistance: AssistanceModel,
    hardware: HardwareSetup,
    twin: TwinParameters,
) -> Wearer:
    device = hardware.device(arm)
    performance = (
        unit.task,
        unit.person,
        arm,
        unit.seed,
        label,
        device.limits.position,
        protocol.trial_duration_s,
    )
    if unit.recorded_motion is not None:
        intent = recorded_intended_motion(unit.recorded_motion, *performance)
    else:
        intent = intended_motion(*performance)
    if twin.model.shoulder_motion == "vertical":
        intent = intent.upright()
    # Dynamics are filled in from the configured plant when the session starts.
    placeholder = LimbDynamics(1.0, 0.0, 0.0)
    noise_seed = clip_seed(unit.seed, "twin-noise", unit.person.id, unit.task.id, arm, label)
    return Wearer(
        intent,
        placeholder,
        HumanControl.of(twin),
        Adaptation.of(twin),
        assistance,
        noise_seed=noise_seed,
    )


def demonstration_table(sessions: dict[str, Path], rate_hz: float) -> pd.DataFrame:
    """The demonstration as an elbow table at ``rate_hz`` (the dataset's): each recorded
    arm's measured motor angle, on the loop's clock."""
    recorded: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for arm, folder in sessions.items():
        telemetry = read_telemetry(SessionPaths(folder).telemetry)
        rows = telemetry[np.isfinite(telemetry["q"].to_numpy())]
        if len(rows) < 2:
            raise InputError(folder, "the demonstration recorded no motion", "q")
        recorded[arm] = (rows["t"].to_numpy(float), rows["q"].to_numpy(float))
    return elbow_table_on_grid(recorded, rate_hz)


def run_demonstration(
    unit: StudyUnit,
    out_dir: Path,
    protocol: SessionProtocol,
    hardware: HardwareSetup,
    rate_hz: float,
    twin: TwinParameters,
    raw: Path | None = None,
) -> dict[str, SessionOutcome]:
    """The exoskeleton worn and unpowered: the subject performs the task while the motor
    records; writes ``out_dir/{arm}/`` per arm and ``out_dir/elbow.parquet`` (with
    ``raw``, the unit's raw folder, each arm recorded there first as ``{arm}/demo/``)."""
    outcomes = {}
    for arm in unit.arms:
        wearer = (
            _wearer(unit, arm, "demo", protocol, AssistanceModel(), hardware, twin)
            if hardware.simulated
            else None
        )
        outcomes[arm] = _run(
            unit,
            arm,
            "demo",
            out_dir / arm,
            protocol,
            hardware,
            model=None,
            dataset=None,
            wearer=wearer,
            twin=twin,
            load=None,
            unpowered=True,
            raw=raw / arm / "demo" if raw is not None else None,
        )
        _check_complete(outcomes[arm])
    table = demonstration_table({arm: o.folder for arm, o in outcomes.items()}, rate_hz)
    with atomic_path(out_dir / DEMO_TABLE) as temporary:
        table.to_parquet(temporary, index=False)
    return outcomes


def import_demonstration(
    unit: StudyUnit, recorded: Path, out_dir: Path, hardware: HardwareSetup, rate_hz: float
) -> dict[str, pd.DataFrame]:
    """A real demonstration recorded on a rig (``exoadapt.subjects.recorded``), decoded
    per arm into ``out_dir/{arm}/`` and as ``out_dir/elbow.parquet``."""
    replies = {
        arm: import_session(recording(recorded, arm, "demo"), hardware.device(arm), out_dir / arm)
        for arm in unit.arms
    }
    with atomic_path(out_dir / DEMO_TABLE) as temporary:
        recorded_demonstration(replies, rate_hz).to_parquet(temporary, index=False)
    return replies


def import_trials(
    unit: StudyUnit,
    recorded: Path,
    out_dir: Path,
    protocol: SessionProtocol,
    hardware: HardwareSetup,
) -> dict[str, list[Path]]:
    """Real trials recorded on a rig, decoded into ``out_dir/{arm}/{label}/``."""
    folders: dict[str, list[Path]] = {}
    for arm in unit.arms:
        folders[arm] = []
        for label, _scored in protocol.trial_labels():
            folder = out_dir / arm / label
            import_session(recording(recorded, arm, label), hardware.device(arm), folder)
            folders[arm].append(folder)
    return folders


def _check_complete(outcome: SessionOutcome) -> None:
    if outcome.summary["stop_reason"] != END_OF_SESSION:
        raise RuntimeError(
            f"{outcome.folder}: the session stopped early "
            f"({outcome.summary['stop_reason']}: {outcome.summary['stop_message']})"
        )


def run_trials(
    unit: StudyUnit,
    out_dir: Path,
    protocol: SessionProtocol,
    hardware: HardwareSetup,
    models: dict[str, Path],
    dataset: Path,
    twin: TwinParameters,
    raw: Path | None = None,
) -> dict[str, list[SessionOutcome]]:
    """The powered trials, per arm in order (familiarisation, then assisted), each tracking
    the adapted model's prediction: ``out_dir/{arm}/{label}/`` (with ``raw``, the unit's
    raw folder, recorded there first; those recorded before are imported). On the twin
    the wearer adapts to the device as it goes, from what it feels, and carries that from
    trial to trial (its expectation after each trial goes to ``{arm}/assistance.json``); a
    trial that stops early (a safety stop) is kept and summarised as it ended, except with
    ``raw``, where it fails the job once recorded (a rig's: the module's docstring)."""
    outcomes: dict[str, list[SessionOutcome]] = {}
    for arm in unit.arms:
        device = hardware.device(arm)
        load = twin_controller_load(unit, arm, device, protocol.gravity_support, twin)
        assistance = AssistanceModel()
        learned = []
        outcomes[arm] = []
        for label, _scored in protocol.trial_labels():
            wearer = (
                _wearer(unit, arm, label, protocol, assistance, hardware, twin)
                if hardware.simulated
                else None
            )
            outcome = _run(
                unit,
                arm,
                label,
                out_dir / arm / label,
                protocol,
                hardware,
                model=models[arm],
                dataset=dataset,
                wearer=wearer,
                twin=twin,
                load=load,
                unpowered=False,
                raw=raw / arm / label if raw is not None else None,
            )
            outcomes[arm].append(outcome)
            if wearer is not None:
                if outcome.imported is not None:  # what it had learned when recorded
                    assistance = _read_assistance(outcome.imported / ASSISTANCE_AFTER)
                else:
                    assistance = wearer.assistance  # learned from what it felt, nothing else
                learned.append({"after": label, **_assistance_document(assistance)})
        if learned:
            atomic_write_json(out_dir / arm / ASSISTANCE_FILE, {"arm": arm, "learned": learned})
    return outcomes


def unassisted_record(
    unit: StudyUnit,
    arm: str,
    label: str,
    protocol: SessionProtocol,
    hardware: HardwareSetup,
    twin: TwinParameters,
) -> pd.DataFrame:
    """The wearer performing trial ``label``'s intended motion with the arm alone: no
    exoskeleton, no motor, no drive friction, the same shoulder motion and motor noise;
    the wearer's record."""
    wearer = _wearer(unit, arm, label, protocol, AssistanceModel(), hardware, twin)
    plant = ElbowPlant()
    limb = limb_setup(unit.segments, unit.task, unit.person)
    configure_plant(plant, dataclasses.replace(limb, worn=False))
    put_wearer_on(plant, wearer, twin)
    wearer.feel = None  # nothing worn, nothing felt
    intent: IntendedMotion = wearer.intent
    for _ in range(round(intent.duration_s / plant.timestep_s)):
        torque = wearer(plant.time, plant.human_q, plant.human_dq)
        plant.step(0.0, torque, plant.timestep_s)
    return wearer.record()


def run_unassisted(
    unit: StudyUnit,
    out_dir: Path,
    protocol: SessionProtocol,
    hardware: HardwareSetup,
    twin: TwinParameters,
) -> dict[str, dict[str, pd.DataFrame]]:
    """The twin's baseline, paired with the scored trials: each assisted trial's intended
    motion performed without the exoskeleton; ``out_dir/{arm}/{label}/human.parquet``."""
    records: dict[str, dict[str, pd.DataFrame]] = {}
    for arm in unit.arms:
        records[arm] = {}
        for label, scored in protocol.trial_labels():
            if not scored:
                continue
            record = unassisted_record(unit, arm, label, protocol, hardware, twin)
            folder = out_dir / arm / label
            folder.mkdir(parents=True, exist_ok=True)
            with atomic_path(folder / HUMAN_FILE) as temporary:
                record.to_parquet(temporary, index=False)
            records[arm][label] = record
    return records


def during_session(record: pd.DataFrame, folder: Path) -> pd.DataFrame:
    """A human record (``human.parquet`` of ``folder``) up to the moment its session
    decided to stop (``summary.json``'s ``stop_time_s``): the damped stop after it ends the
    session, it is not the motion compared against the same motion without the device. A
    folder without a summary (an unassisted baseline) is kept whole."""
    summary = SessionPaths(folder).summary
    if not summary.is_file():
        return record
    stop_s = float(read_json(summary)["stop_time_s"])
    return record[record["t"] <= stop_s + 1e-9].reset_index(drop=True)


def _assistance_document(model: AssistanceModel) -> dict[str, list[float]]:
    return {"fast": list(model.fast), "slow": list(model.slow)}


def _read_assistance(path: Path) -> AssistanceModel:
    document = read_json(path)
    try:
        return AssistanceModel(tuple(document["fast"]), tuple(document["slow"]))
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"not a wearer's assistance model: {error!r}") from None


def read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise InputError(path, f"not a readable JSON file: {error}") from None
