"""The per-subject experiment's settings (config blocks ``sessions`` and ``hardware``) and
the unit it runs on: one subject doing one task.

Protocol, per subject, task and arm (as in the paper, with the twin's additions named):
a demonstration with the exoskeleton worn but unpowered; adaptation of the meta-learned
model on it in five steps; familiarisation trials (the twin's wearer learns what the
device does; recorded, not scored); the assisted trials that are scored; and the
unassisted baseline, the arm without the device.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from exoadapt.anthropometry import GravityModel, SegmentParameters, SubjectProfile
from exoadapt.catalogue.cohort import Person
from exoadapt.catalogue.tasks import Task
from exoadapt.control.controller import REFERENCE_TIMINGS, LoadModel
from exoadapt.control.device import DEVICE_FILE, Device, read_device
from exoadapt.control.plant import GRAVITY_M_S2
from exoadapt.twin.recorded_motion import RecordedMotion

INTERFACES = ("virtual", "socketcan")
SUPPORTS = ("sustained", "full")
PREDICTORS = ("network", "zero_order_hold", "constant_velocity")


@dataclass(frozen=True)
class SessionProtocol:
    """How each subject's sessions run (config ``sessions``)."""

    trial_duration_s: float = 10.0  # each session's length (the performance is cut to it)
    familiarisation_trials: int = 1
    assisted_trials: int = 5
    rate_hz: float = 500.0
    kp: float = 20.0  # N m/rad, the controller's stiffness about the reference
    kd: float = 0.5  # N m s/rad
    # The reference: the adapted model's forecast this many dataset samples ahead (1 at
    # 100 Hz: the paper's q_hat_{k+1}, 10 ms), put in force as ``reference`` says: "lead"
    # (the paper's) commands each forecast as soon as it is made, so the device runs h
    # ahead of the arm; "aligned" commands it at the time it is meant for, so the command
    # is an estimate of the present angle and leads nothing. Under "lead", tracking a
    # forecast h ahead with stiffness kp pushes along the motion like a velocity gain of
    # kp h; beyond kd it is negative damping the wearer must absorb (README, "Sessions").
    horizon_steps: int = 1
    reference: str = "lead"
    # What forecasts: the adapted network ("network"), or a reference without learning
    # ("zero_order_hold", "constant_velocity": the ablations)
    predictor: str = "network"
    timing: str = "lockstep"  # the twin in simulated time ("real": wall clock)
    # "sustained": the gravity compensation scaled so that its peak is the motor's
    # continuous torque (what the drive can hold for a whole session); "full": the paper's
    # g_hat(q) = m g l sin q, clipped by the drive's limits (heavy loads then run into the
    # thermal budget and the support changes within a trial).
    gravity_support: str = "sustained"

    def __post_init__(self) -> None:
        if not (self.trial_duration_s > 1 and self.rate_hz > 0):
            raise ValueError("sessions: trial_duration_s must exceed 1 s and rate_hz be > 0")
        if self.horizon_steps < 1:
            raise ValueError("sessions.horizon_steps must be at least 1")
        if self.assisted_trials < 1 or self.familiarisation_trials < 0:
            raise ValueError("sessions: at least one assisted trial, familiarisation >= 0")
        if self.reference not in REFERENCE_TIMINGS:
            raise ValueError(
                f"sessions.reference must be one of {REFERENCE_TIMINGS}, got {self.reference!r}"
            )
        if self.predictor not in PREDICTORS:
            raise ValueError(f"sessions.predictor must be one of {PREDICTORS}")
        if self.timing not in ("lockstep", "real"):
            raise ValueError(f"sessions.timing must be lockstep or real, got {self.timing!r}")
        if self.gravity_support not in SUPPORTS:
            raise ValueError(f"sessions.gravity_support must be one of {SUPPORTS}")

    @classmethod
    def from_config(cls, block: Mapping[str, Any]) -> SessionProtocol:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in block.items() if k in names})

    def trial_labels(self) -> list[tuple[str, bool]]:
        """(label, scored) of every powered trial in order."""
        return [
            (f"familiarisation_{k}", False) for k in range(1, self.familiarisation_trials + 1)
        ] + [(f"assisted_{k}", True) for k in range(1, self.assisted_trials + 1)]

    def scored_labels(self) -> list[str]:
        """The assisted trials' labels, the ones scored and paired with a baseline."""
        return [label for label, scored in self.trial_labels() if scored]


@dataclass(frozen=True)
class HardwareSetup:
    """Where the sessions run (config ``hardware``): the twin (``virtual``) or a real rig."""

    interface: str = "virtual"
    channel: str = "can0"
    motor_ids: Mapping[str, int] = field(default_factory=lambda: {"right": 1, "left": 2})
    firmware: str | None = None  # None: the device file's
    device_file: Path = DEVICE_FILE
    # The append-only folder a rig's sessions are recorded into before they are copied
    # into the rules' outputs (exoadapt.subjects.sessions); on the twin only when
    # raw_sessions_on_twin.
    raw_sessions: Path = Path("rig")
    raw_sessions_on_twin: bool = False

    def __post_init__(self) -> None:
        if self.interface not in INTERFACES:
            raise ValueError(f"hardware.interface must be one of {INTERFACES}")

    @property
    def simulated(self) -> bool:
        return self.interface == "virtual"

    @property
    def raw_root(self) -> Path | None:
        """Where this setup's sessions are recorded first, or None (straight into the
        outputs: the twin, unless asked)."""
        if self.simulated and not self.raw_sessions_on_twin:
            return None
        return self.raw_sessions

    def raw_unit(self, subject: str, task: str) -> Path | None:
        """The raw folder of one subject's task, or None (see ``raw_root``)."""
        root = self.raw_root
        return None if root is None else root / subject / task

    @property
    def thermal_state(self) -> Path | None:
        """The motors' thermal states, carried from session to session: on a rig only (on
        the twin the wall-clock time between sessions would make its results depend on
        when they ran)."""
        return None if self.simulated else self.raw_sessions / "thermal"

    @classmethod
    def from_config(cls, block: Mapping[str, Any], repo: Path) -> HardwareSetup:
        device_file = Path(block.get("device_file", DEVICE_FILE))
        raw = Path(block.get("raw_sessions", "rig"))
        return cls(
            interface=block.get("interface", "virtual"),
            channel=block.get("channel", "can0"),
            motor_ids=dict(block.get("motor_ids", {"right": 1, "left": 2})),
            firmware=block.get("firmware"),
            device_file=device_file if device_file.is_absolute() else repo / device_file,
            raw_sessions=raw if raw.is_absolute() else repo / raw,
            raw_sessions_on_twin=bool(block.get("raw_sessions_on_twin", False)),
        )

    def device(self, arm: str) -> Device:
        device = read_device(self.device_file, self.firmware)
        return dataclasses.replace(device, motor_id=int(self.motor_ids[arm]))


@dataclass(frozen=True)
class StudyUnit:
    """One subject doing one task: who, what, and the subject's arm segments."""

    person: Person
    task: Task
    segments: Mapping[str, SegmentParameters]
    gravity: Mapping[str, GravityModel]  # per arm used
    seed: int
    # On the twin: the real recording the subject performs instead of the task generator's
    # motion (config sessions.recorded_intent); None: the generator's.
    recorded_motion: RecordedMotion | None = None

    @classmethod
    def of(
        cls,
        profile: SubjectProfile,
        task: Task,
        seed: int,
        recorded_motion: RecordedMotion | None = None,
    ) -> StudyUnit:
        gravity = {model.arm: model for model in profile.gravity if model.task == task.id}
        missing = [arm for arm in task.sides if arm not in gravity]
        if missing:
            raise ValueError(f"the profile of {profile.person.id} has no {task.id} {missing} arm")
        return cls(profile.person, task, profile.segments, gravity, seed, recorded_motion)

    @property
    def arms(self) -> tuple[str, ...]:
        return tuple(self.task.sides)


def read_rule_unit(smk: Any) -> StudyUnit:
    """The unit of a session rule (its ``snakemake`` object): the profile and catalogue
    inputs, the task wildcard, the workflow seed, and the recording it performs if its
    ``intent`` input names one."""
    return read_unit(
        smk.input.profile,
        smk.input.tasks,
        smk.input.cohort,
        smk.wildcards.task,
        smk.params.seed,
        recorded_intent=list(smk.input.get("intent", [])),
    )


def recorded_intent(
    block: Mapping[str, str], task_ids: Sequence[str], recordings: Sequence[str]
) -> dict[str, str]:
    """config ``sessions.recorded_intent`` (task -> "{source}/{clip}") checked: every task
    in the catalogue, every recording one of the study's (``recordings``, as
    "{source}/{clip}")."""
    for task, clip in block.items():
        if task not in task_ids:
            raise ValueError(f"sessions.recorded_intent: unknown task {task!r}")
        if clip not in recordings:
            raise ValueError(
                f"sessions.recorded_intent.{task}: {clip!r} is not a real recording or video "
                f"of motion.real / video.clips ({sorted(recordings)})"
            )
    return dict(block)


def recorded_intent_files(intent: Mapping[str, str], task: str) -> list[str]:
    """The retargeted recording (.npz, .parquet) ``task``'s sessions perform, or none."""
    if task not in intent:
        return []
    return [f"results/retarget/{intent[task]}{suffix}" for suffix in (".npz", ".parquet")]


def controller_load(
    gravity: GravityModel,
    exo_link_moment_kg_m: float,
    exo_link_mass_kg: float,
    device: Device,
    support: str,
    estimate_scale: float = 1.0,
) -> LoadModel:
    """The controller's g_hat for one arm: the subject's forearm, hand and load (the
    profile's lumped model, its first moment times ``estimate_scale``: a wrong estimate)
    plus the exoskeleton's link, scaled for ``support``."""
    if not (math.isfinite(estimate_scale) and estimate_scale > 0):
        raise ValueError(f"estimate_scale {estimate_scale} must be positive")
    arm_moment = estimate_scale * gravity.mass_kg * gravity.moment_arm_m
    moment = arm_moment + exo_link_moment_kg_m
    mass = estimate_scale * gravity.mass_kg + exo_link_mass_kg
    scale = 1.0
    if support == "sustained":
        scale = min(1.0, device.limits.continuous_torque_nm / (moment * GRAVITY_M_S2))
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"cannot scale a gravity model of moment {moment} kg m")
    return LoadModel.lumped(mass * scale, moment / mass)


def read_unit(
    profile_path: str | Path,
    tasks_path: str | Path,
    cohort_path: str | Path,
    task_id: str,
    seed: int,
    recorded_intent: Sequence[str | Path] = (),
) -> StudyUnit:
    """The unit of a rule: the subject's profile file and a task of the catalogue; with
    ``recorded_intent`` (a retargeted recording's .npz and .parquet) performing that
    recording (``exoadapt.twin.recorded_motion``)."""
    from exoadapt.anthropometry import read_subject_profile
    from exoadapt.catalogue import read_catalogue

    catalogue = read_catalogue(tasks_path, cohort_path)
    task = catalogue.tasks[task_id]
    recorded = None
    if recorded_intent:
        from exoadapt.twin.recorded_motion import read_recorded_motion

        files = [Path(p) for p in recorded_intent]
        npz = [p for p in files if p.suffix == ".npz"]
        table = [p for p in files if p.suffix == ".parquet"]
        if len(npz) != 1 or len(table) != 1 or len(files) != 2:
            raise ValueError(f"recorded_intent needs one .npz and one .parquet, got {files}")
        recorded = read_recorded_motion(npz[0], table[0], task.sides)
    return StudyUnit.of(read_subject_profile(profile_path), task, seed, recorded)
