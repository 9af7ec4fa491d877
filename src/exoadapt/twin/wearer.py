"""The simulated wearer of the digital twin: the motion a subject intends, and the elbow
torque the subject applies to produce it (DESIGN section 2).

**Intended motion.** A new performance of the task by the subject, drawn from the
synthetic library's generator (``exoadapt.motion.synthetic.performed_angles``: the
subject's tempo, amplitude, range and variability) with its own random stream, so it is
never a clip the network trained on. The elbow flexion is kept inside the exoskeleton's
soft position limits (the worn device's stops bound the motion) and splined, so that its
velocity and acceleration exist at every physics step.

**Human torque.** A feedforward command plus impedance feedback (the classical model of
voluntary movement under perturbation: an internal model for the expected dynamics, and
muscle stiffness and reflexes for the rest):

    tau_h(t) = ID(q_i, dq_i, ddq_i) - A(q_i, dq_i)
               + K0 (q_i - q) + B0 (dq_i - dq)                              intrinsic
               + Kr (q_i - q)(t - d) + Br (dq_i - dq)(t - d)                 reflex, delayed d

with q_i the intended angle. ``ID`` is the inverse dynamics of what the wearer moves
(forearm, hand, load and, when worn, the exoskeleton's link and the motor's reflected
rotor inertia): the wearer knows their own limb and the unpowered device. ``A`` is the
wearer's internal model of the assistance, a function of the limb's state learned trial
by trial (force fields are learned as functions of state: Shadmehr and Mussa-Ivaldi 1994,
J Neurosci 14:3208; trial-by-trial update: Thoroughman and Shadmehr 2000, Nature 407:742).
Before the first powered trial it is zero, so the first trials fight the device until the
wearer learns what it does. The torque saturates at the subject's strength.

Nothing here knows the controller: the effort left to the wearer is what the physics
leaves. Assistance that pushes where the wearer is going lowers it; a late or wrong
reference makes the device push elsewhere, the feedback resists, and the effort rises
(tested in ``tests/test_twin_wearer.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from exoadapt.anthropometry import SegmentParameters
from exoadapt.catalogue.cohort import Person
from exoadapt.catalogue.tasks import Task
from exoadapt.control.device import Span
from exoadapt.control.plant import GRAVITY_M_S2, ElbowPlant
from exoadapt.motion.synthetic import clip_seed, performed_angles
from exoadapt.retarget.contract import elbow_table_of

INTENT_RATE_HZ = 100.0  # the generator's sampling of the intended motion (splined after)
LIMIT_MARGIN_RAD = 0.08  # the intended motion stays this far inside the soft limits


# --- Intended motion -----------------------------------------------------------------
@dataclass(frozen=True)
class IntendedMotion:
    """Intended elbow flexion q_i(t), rad, from t = 0 to ``duration_s``; held after."""

    times: NDArray[np.float64]
    q: NDArray[np.float64]
    _spline: CubicSpline = field(repr=False, compare=False)

    @classmethod
    def of(cls, times: NDArray[np.float64], q: NDArray[np.float64]) -> IntendedMotion:
        times, q = np.asarray(times, float), np.asarray(q, float)
        if times.ndim != 1 or times.shape != q.shape or len(times) < 4:
            raise ValueError("an intended motion needs matching 1-D times and angles (>= 4)")
        if not (np.all(np.isfinite(q)) and np.all(np.diff(times) > 0)):
            raise ValueError("an intended motion needs finite angles at increasing times")
        return cls(times, q, CubicSpline(times, q, bc_type="clamped"))

    @property
    def duration_s(self) -> float:
        return float(self.times[-1])

    def state(self, t: float) -> tuple[float, float, float]:
        """(q, dq, ddq) at ``t``; at rest on the end angles outside the recording."""
        if t <= self.times[0]:
            return float(self.q[0]), 0.0, 0.0
        if t >= self.times[-1]:
            return float(self.q[-1]), 0.0, 0.0
        spline = self._spline
        return float(spline(t)), float(spline(t, 1)), float(spline(t, 2))

    def table(self) -> pd.DataFrame:
        """An elbow table (``exoadapt.retarget.contract``) of this motion, both arms equal."""
        return elbow_table_of(self.times, self.q, self._spline(self.times, 1))


def _inside(q: NDArray[np.float64], span: Span, margin: float) -> NDArray[np.float64]:
    """Smoothly into [low + margin, high - margin] (softplus at both ends, 0.03 rad wide)."""
    low, high, width = span.low + margin, span.high - margin, 0.03
    q = low + width * np.logaddexp(0.0, (q - low) / width)
    return high - width * np.logaddexp(0.0, (high - q) / width)


def intended_motion(
    task: Task,
    person: Person,
    arm: str,
    seed: int,
    label: str,
    span: Span,
    max_duration_s: float | None = None,
) -> IntendedMotion:
    """The subject's new performance of ``task`` with ``arm`` (rad), its random stream from
    the workflow ``seed`` and ``label`` (e.g. "demo", "trial-3"), cut to ``max_duration_s``."""
    if arm not in task.sides:
        raise ValueError(f"task {task.id!r} is performed with {task.arms}, not the {arm} arm")
    rng = np.random.default_rng(clip_seed(seed, "twin", person.id, task.id, arm, label))
    angles = performed_angles(task, person, rng, INTENT_RATE_HZ)
    times = angles.times
    q = np.deg2rad(angles.arms[arm]["elbow_flexion"])
    if max_duration_s is not None:
        keep = times <= max_duration_s + 1e-9
        times, q = times[keep], q[keep]
    return IntendedMotion.of(times, _inside(q, span, LIMIT_MARGIN_RAD))


# --- The limb and the worn device ----------------------------------------------------
@dataclass(frozen=True)
class LimbSetup:
    """What moves about the elbow: the subject's forearm and hand, this arm's share of the
    task's load at its moment arm, and whether the exoskeleton is worn."""

    forearm: SegmentParameters
    hand: SegmentParameters
    load_kg: float
    load_lever_m: float
    worn: bool = True


def limb_setup(
    segments: dict[str, SegmentParameters], task: Task, person: Person, worn: bool = True
) -> LimbSetup:
    """From a subject profile's segments and the task table's load."""
    return LimbSetup(
        forearm=segments["forearm"],
        hand=segments["hand"],
        load_kg=task.load.per_arm_kg(len(task.sides)),
        load_lever_m=task.load.moment_arm_for(person.height_m),
        worn=worn,
    )


def configure_plant(plant: ElbowPlant, limb: LimbSetup) -> None:
    """Give ``plant`` the subject's segments and load; without the device (``worn=False``)
    the exoskeleton's link weighs nothing and the joint has no rotor inertia or drive
    friction (the unassisted baseline: the arm alone)."""
    model = plant.model
    forearm, hand = model.body("forearm").id, model.body("hand").id
    load = model.body("load").id

    def segment(body: int, parameters: SegmentParameters) -> None:
        sagittal, transverse, longitudinal = parameters.inertia_about_com_kg_m2
        model.body_mass[body] = parameters.mass_kg
        model.body_ipos[body] = (0.0, 0.0, -parameters.com_from_proximal_m)
        model.body_inertia[body] = (transverse, sagittal, longitudinal)  # y: the hinge axis

    segment(forearm, limb.forearm)
    segment(hand, limb.hand)
    model.body_pos[hand] = (0.0, 0.0, -limb.forearm.length_m)
    # The load's body hangs from the hand: its lever is measured from the elbow.
    model.body_pos[load] = (0.0, 0.0, -(limb.load_lever_m - limb.forearm.length_m))
    if not limb.worn:
        exo = model.body("exo_link").id
        model.body_mass[exo] = 0.0
        model.body_inertia[exo] = 0.0
        plant.set_output_friction(0.0, 0.0)
        model.dof_armature[:] = 0.0
    plant.load_kg = limb.load_kg  # also refreshes the model's derived constants


@dataclass(frozen=True)
class LimbDynamics:
    """The inverse dynamics the wearer's internal model holds: I ddq + b dq + M g sin q."""

    inertia_kg_m2: float
    damping_nm_s_per_rad: float
    mass_moment_kg_m: float  # sum m l, so gravity's torque is M g sin q

    @classmethod
    def of(cls, plant: ElbowPlant) -> LimbDynamics:
        dof = int(plant.model.jnt_dofadr[plant.model.joint("elbow").id])
        return cls(
            inertia_kg_m2=plant.inertia_kg_m2(),
            damping_nm_s_per_rad=float(plant.model.dof_damping[dof]),
            mass_moment_kg_m=plant.model_gravity_torque(math.pi / 2) / GRAVITY_M_S2,
        )

    def torque(self, q: float, dq: float, ddq: float) -> float:
        return (
            self.inertia_kg_m2 * ddq
            + self.damping_nm_s_per_rad * dq
            + self.mass_moment_kg_m * GRAVITY_M_S2 * math.sin(q)
        )


# --- The wearer's control --------------------------------------------------------------
@dataclass(frozen=True)
class HumanControl:
    """The wearer's impedance and its limits (nominal values from the literature).

    Elbow stiffness during slow voluntary movement is of the order of 5-20 N m/rad
    (Bennett, Hollerbach, Xu and Hunter 1992, Exp Brain Res 88:433); the long-latency
    stretch reflex of the elbow flexors answers after about 50 ms (Lee and Tatton 1975).
    A young adult's isometric elbow flexion strength is 50-70 N m; 60 is used."""

    stiffness_nm_per_rad: float = 12.0
    damping_nm_s_per_rad: float = 0.8
    reflex_stiffness_nm_per_rad: float = 20.0
    reflex_damping_nm_s_per_rad: float = 1.0
    reflex_delay_s: float = 0.05
    strength_nm: float = 60.0
    learning_rate: float = 0.8  # the share of last trial's assistance learned, per trial

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"HumanControl.{name} must be finite and >= 0, got {value}")
        if self.learning_rate > 1:
            raise ValueError("HumanControl.learning_rate is a share, at most 1")


# The wearer's basis for the device's torque: Gaussian primitives tuned to the elbow angle
# (a smooth function of q, clipping included) and a linear velocity term, as the motor
# primitives of Thoroughman and Shadmehr (2000).
PRIMITIVE_CENTRES_RAD = tuple(np.linspace(0.0, 2.5, 11).tolist())
PRIMITIVE_WIDTH_RAD = 0.25
RIDGE = 1e-3  # a little shrinkage, so that primitives the trial never visited stay near 0


def assistance_features(q: NDArray[np.float64], dq: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 2 + primitives): the state the wearer's model of the device's torque is a
    function of: 1, dq, and a Gaussian of q around each centre."""
    q, dq = np.atleast_1d(np.asarray(q, float)), np.atleast_1d(np.asarray(dq, float))
    centres = np.asarray(PRIMITIVE_CENTRES_RAD)
    bumps = np.exp(-0.5 * ((q[:, None] - centres[None, :]) / PRIMITIVE_WIDTH_RAD) ** 2)
    return np.column_stack([np.ones_like(q), dq, bumps])


FEATURE_COUNT = 2 + len(PRIMITIVE_CENTRES_RAD)


@dataclass(frozen=True)
class AssistanceModel:
    """The wearer's expectation of the device's torque, A(q, dq) = w . phi(q, dq)."""

    weights: tuple[float, ...] = (0.0,) * FEATURE_COUNT

    def __post_init__(self) -> None:
        if len(self.weights) != FEATURE_COUNT:
            raise ValueError(f"an assistance model has {FEATURE_COUNT} weights")

    def torque(self, q: float, dq: float) -> float:
        return float(assistance_features(q, dq)[0] @ np.asarray(self.weights))

    def learned(
        self,
        q: NDArray[np.float64],
        dq: NDArray[np.float64],
        device_torque: NDArray[np.float64],
        rate: float,
    ) -> AssistanceModel:
        """After a trial: move ``rate`` of the way to the (ridge) least-squares fit of the
        device's torque over the trial's states (non-finite samples left out)."""
        features = assistance_features(q, dq)
        torque = np.asarray(device_torque, float)
        keep = np.all(np.isfinite(features), axis=1) & np.isfinite(torque)
        if keep.sum() < FEATURE_COUNT * 10:
            return self
        x, y = features[keep], torque[keep]
        gram = x.T @ x + RIDGE * len(y) * np.eye(FEATURE_COUNT)
        fit = np.linalg.solve(gram, x.T @ y)
        old = np.asarray(self.weights)
        return AssistanceModel(tuple(float(v) for v in old + rate * (fit - old)))


class Wearer:
    """The human's elbow torque for ``ElbowPlant``/``MotorEmulator`` (``HumanTorque``:
    called once per physics step with (t, q, dq)), recording what it did."""

    def __init__(
        self,
        intent: IntendedMotion,
        dynamics: LimbDynamics,
        control: HumanControl = HumanControl(),
        assistance: AssistanceModel = AssistanceModel(),
        timestep_s: float = 0.001,
    ) -> None:
        self.intent = intent
        self.dynamics = dynamics
        self.control = control
        self.assistance = assistance
        self._delay_steps = max(0, round(control.reflex_delay_s / timestep_s))
        self._rows: list[tuple[float, float, float, float, float, float, float]] = []
        self._errors: list[tuple[float, float]] = []  # (q_i - q, dq_i - dq) per call

    def __call__(self, t: float, q: float, dq: float) -> float:
        c = self.control
        q_i, dq_i, ddq_i = self.intent.state(t)
        feedforward = self.dynamics.torque(q_i, dq_i, ddq_i) - self.assistance.torque(q_i, dq_i)
        error, rate_error = q_i - q, dq_i - dq
        self._errors.append((error, rate_error))
        delayed = (
            self._errors[-1 - self._delay_steps]
            if len(self._errors) > self._delay_steps
            else (0.0, 0.0)
        )
        torque = (
            feedforward
            + c.stiffness_nm_per_rad * error
            + c.damping_nm_s_per_rad * rate_error
            + c.reflex_stiffness_nm_per_rad * delayed[0]
            + c.reflex_damping_nm_s_per_rad * delayed[1]
        )
        torque = min(max(torque, -c.strength_nm), c.strength_nm)
        self._rows.append((t, q_i, dq_i, q, dq, torque, feedforward))
        return torque

    def record(self) -> pd.DataFrame:
        """One row per physics step: t, q_intended, dq_intended, q, dq (rad, rad/s),
        torque_human and its feedforward part (N m)."""
        columns = [
            "t",
            "q_intended",
            "dq_intended",
            "q",
            "dq",
            "torque_human",
            "torque_feedforward",
        ]
        return pd.DataFrame(
            np.asarray(self._rows, dtype=float).reshape(-1, len(columns)), columns=columns
        )


@dataclass(frozen=True)
class Effort:
    """How hard the wearer worked over a trial."""

    rms_torque_nm: float
    mean_abs_torque_nm: float
    impulse_nm_s: float  # integral of |tau| dt
    rms_intent_error_rad: float  # how far the arm was from where the wearer meant it to be

    @classmethod
    def of(cls, record: pd.DataFrame) -> Effort:
        torque = record["torque_human"].to_numpy()
        t = record["t"].to_numpy()
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        error = record["q_intended"].to_numpy() - record["q"].to_numpy()
        return cls(
            rms_torque_nm=float(np.sqrt(np.mean(torque**2))),
            mean_abs_torque_nm=float(np.mean(np.abs(torque))),
            impulse_nm_s=float(np.sum(np.abs(torque)) * dt),
            rms_intent_error_rad=float(np.sqrt(np.mean(error**2))),
        )
