"""The simulated wearer of the digital twin: the motion a subject intends, and the elbow
torque the subject applies to produce it (the project's design document, "The twin").

**Intended motion.** A new performance of the task by the subject, drawn from the
synthetic library's generator (``exoadapt.motion.synthetic.performed_angles``: the
subject's tempo, amplitude, range and variability) with its own random stream, so it is
never a clip the network trained on; or a retargeted real recording. The elbow flexion is
kept inside the exoskeleton's soft position limits (the worn device's stops bound the
motion) and splined, so that its velocity and acceleration exist at every physics step;
the shoulder's flexion comes with it (the plant's upper arm follows it).

**Human torque.** A feedforward command plus impedance feedback (the classical model of
voluntary movement under perturbation: an internal model for the expected dynamics, and
muscle stiffness and reflexes for the rest), with signal-dependent noise:

    tau_h(t) = [ID(q_i, dq_i, ddq_i; shoulder) - A(q_i, dq_i)
               + K0 (q_i - q) + B0 (dq_i - dq)                              intrinsic
               + Kr (q_i - q)(t - d) + Br (dq_i - dq)(t - d)] (1 + cv eta(t))  reflex, noise

with q_i the intended angle and q the human elbow's. ``ID`` is the inverse dynamics of the
wearer's own forearm, hand and load, gravity acting at shoulder plus elbow angle. ``A`` is
the wearer's expectation of the torque the device puts on the arm, a function of the limb's
state (force fields are learned as functions of state: Shadmehr and Mussa-Ivaldi 1994, J
Neurosci 14:3208). ``eta`` is unit white noise through two muscle-activation filters, so
the noise's SD is ``cv`` times the command (Harris and Wolpert 1998). The torque saturates
at the subject's strength.

**What the wearer senses and learns.** Only what a person can: the torque the device
exerts on the forearm through the cuff (the plant's physics, ``feel``), at the state its
own proprioception reports. Every movement (``adaptation_interval`` of performance) the
unexpected part of the felt torque, fitted over the states just visited, updates a fast
and a slow process (the two-state model of Smith, Ghazizadeh and Shadmehr 2006), whose sum
is ``A``; the state carries from trial to trial. The drive's telemetry never reaches it.

Nothing here knows the controller: the effort left to the wearer is what the physics
leaves. Assistance that pushes where the wearer is going lowers it; a late or wrong
reference makes the device push elsewhere, the feedback resists, and the effort rises
(tested in ``tests/test_twin_wearer.py``). Every value comes from ``config/twin.yaml``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from exoadapt.anthropometry import SegmentParameters
from exoadapt.catalogue.cohort import Person
from exoadapt.catalogue.tasks import Task
from exoadapt.control.device import Span
from exoadapt.control.plant import GRAVITY_M_S2, ElbowPlant
from exoadapt.motion.synthetic import clip_seed, performed_angles
from exoadapt.retarget.contract import elbow_table_of
from exoadapt.twin.parameters import TwinParameters
from exoadapt.twin.recorded_motion import RecordedMotion

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

INTENT_RATE_HZ = 100.0  # the generator's sampling of the intended motion (splined after)
LIMIT_MARGIN_RAD = 0.08  # the intended motion stays this far inside the soft limits


# --- Intended motion -----------------------------------------------------------------
@dataclass(frozen=True)
class IntendedMotion:
    """Intended elbow flexion q_i(t), rad, from t = 0 to ``duration_s``; held after; and
    the shoulder's flexion (rad, 0: the upper arm hanging) that comes with it."""

    times: NDArray[np.float64]
    q: NDArray[np.float64]
    shoulder: NDArray[np.float64]
    _spline: CubicSpline = field(repr=False, compare=False)
    # The same numbers as Python lists, for ``state`` and ``shoulder_at``, called once per
    # physics step: scipy's and numpy's per-call set-up cost more than their arithmetic.
    _breaks: list[float] = field(init=False, repr=False, compare=False)
    _pieces: list[tuple[float, float, float, float]] = field(init=False, repr=False, compare=False)
    _shoulder: list[float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # field(init=False) on a frozen dataclass: set once, here.
        object.__setattr__(self, "_breaks", [float(t) for t in self.times])
        pieces = list(zip(*(row.tolist() for row in self._spline.c), strict=True))
        object.__setattr__(self, "_pieces", pieces)
        object.__setattr__(self, "_shoulder", [float(a) for a in self.shoulder])

    @classmethod
    def of(
        cls,
        times: NDArray[np.float64],
        q: NDArray[np.float64],
        shoulder: NDArray[np.float64] | None = None,
    ) -> IntendedMotion:
        times, q = np.asarray(times, float), np.asarray(q, float)
        shoulder = np.zeros_like(q) if shoulder is None else np.asarray(shoulder, float)
        if times.ndim != 1 or times.shape != q.shape or len(times) < 4:
            raise ValueError("an intended motion needs matching 1-D times and angles (>= 4)")
        if shoulder.shape != q.shape:
            raise ValueError("an intended motion's shoulder angles must match its elbow's")
        finite = np.all(np.isfinite(q)) and np.all(np.isfinite(shoulder))
        if not (finite and np.all(np.diff(times) > 0)):
            raise ValueError("an intended motion needs finite angles at increasing times")
        # scipy here, not at the top: the session jobs that build no wearer import this
        # module too, and scipy.interpolate and .signal take a second or two to import.
        from scipy.interpolate import CubicSpline

        return cls(times, q, shoulder, CubicSpline(times, q, bc_type="clamped"))

    def shoulder_at(self, t: float) -> float:
        """The shoulder's flexion at ``t`` (linear between samples, held at the ends): the
        arithmetic of ``np.interp``, bit for bit, without its per-call set-up."""
        breaks, angles = self._breaks, self._shoulder
        if t <= breaks[0]:
            return angles[0]
        if t >= breaks[-1]:
            return angles[-1]
        j = bisect_right(breaks, t) - 1
        if breaks[j] == t:
            return angles[j]
        slope = (angles[j + 1] - angles[j]) / (breaks[j + 1] - breaks[j])
        return slope * (t - breaks[j]) + angles[j]

    def upright(self) -> IntendedMotion:
        """The same elbow motion with the upper arm hanging still."""
        return IntendedMotion(self.times, self.q, np.zeros_like(self.q), self._spline)

    @property
    def duration_s(self) -> float:
        return float(self.times[-1])

    def state(self, t: float) -> tuple[float, float, float]:
        """(q, dq, ddq) at ``t``; at rest on the end angles outside the recording."""
        if t <= self.times[0]:
            return float(self.q[0]), 0.0, 0.0
        if t >= self.times[-1]:
            return float(self.q[-1]), 0.0, 0.0
        # The spline's piece at t, evaluated with scipy's own order of operations (its
        # PPoly.__call__, bit for bit), value and both derivatives from one lookup.
        breaks = self._breaks
        piece = min(bisect_right(breaks, t) - 1, len(breaks) - 2)
        c3, c2, c1, c0 = self._pieces[piece]
        s = t - breaks[piece]
        s2 = s * s
        q = 0.0 + c0 + c1 * s + c2 * s2 + c3 * (s2 * s)
        dq = 0.0 + c1 + c2 * s * 2.0 + c3 * s2 * 3.0
        ddq = 0.0 + c2 * 2.0 + c3 * s * 6.0
        return q, dq, ddq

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
    shoulder = np.deg2rad(angles.arms[arm]["shoulder_flexion"])
    if max_duration_s is not None:
        keep = times <= max_duration_s + 1e-9
        times, q, shoulder = times[keep], q[keep], shoulder[keep]
    return IntendedMotion.of(times, _inside(q, span, LIMIT_MARGIN_RAD), shoulder)


def recorded_intended_motion(
    recording: RecordedMotion,
    task: Task,
    person: Person,
    arm: str,
    seed: int,
    label: str,
    span: Span,
    duration_s: float,
) -> IntendedMotion:
    """The subject's performance ``label`` of ``task`` with ``arm``: a stretch of a real
    recording (``exoadapt.twin.recorded_motion``) as long as the session, its offset
    drawn from the workflow ``seed``, the subject, task, arm and label."""
    if arm not in task.sides:
        raise ValueError(f"task {task.id!r} is performed with {task.arms}, not the {arm} arm")
    times, q, shoulder = recording.stretch(arm, duration_s, seed, person.id, task.id, arm, label)
    return IntendedMotion.of(times, _inside(q, span, LIMIT_MARGIN_RAD), shoulder)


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
        if plant.coupling is not None:
            raise ValueError("the arm alone goes on a rigid plant, not on the cuffs")
        exo = model.body("exo_link").id
        model.body_mass[exo] = 0.0
        model.body_inertia[exo] = 0.0
        plant.set_output_friction(0.0, 0.0)
        model.dof_armature[:] = 0.0
    plant.load_kg = limb.load_kg  # also refreshes the model's derived constants


def configure_device(plant: ElbowPlant, twin: TwinParameters) -> None:
    """Give ``plant`` the exoskeleton's masses of ``twin``: the forearm link (and, on the
    cuffs, the frame with the motor)."""
    model = plant.model
    link = model.body("exo_link").id
    base_mass = float(model.body_mass[link])
    scale = twin.si("device", "link_mass") / base_mass if base_mass > 0 else 1.0
    model.body_mass[link] = twin.si("device", "link_mass")
    model.body_inertia[link] = model.body_inertia[link] * scale
    model.body_ipos[link] = (0.0, 0.0, -twin.si("device", "link_com"))
    if plant.coupling is not None:
        frame = model.body("exo_frame").id
        model.body_mass[frame] = twin.si("device", "frame_mass")
    plant.refresh()


@dataclass(frozen=True)
class LimbDynamics:
    """The inverse dynamics the wearer's internal model holds of what it moves itself:
    I ddq + b dq + M g sin(shoulder + q)."""

    inertia_kg_m2: float
    damping_nm_s_per_rad: float
    mass_moment_kg_m: float  # sum m l, so gravity's torque is M g sin(shoulder + q)

    @classmethod
    def of(cls, plant: ElbowPlant) -> LimbDynamics:
        """The wearer's own limb on a compliant plant (the device is felt at the cuff);
        on a rigid one everything on the hinge (the wearer knows the unpowered device)."""
        dof = int(plant.model.jnt_dofadr[plant.model.joint("elbow").id])
        rigid = plant.coupling is None
        gravity = plant.model_gravity_torque if rigid else plant.human_gravity_torque
        return cls(
            inertia_kg_m2=plant.inertia_kg_m2(),
            damping_nm_s_per_rad=float(plant.model.dof_damping[dof]),
            mass_moment_kg_m=gravity(math.pi / 2) / GRAVITY_M_S2,
        )

    def torque(self, q: float, dq: float, ddq: float, shoulder: float = 0.0) -> float:
        return (
            self.inertia_kg_m2 * ddq
            + self.damping_nm_s_per_rad * dq
            + self.mass_moment_kg_m * GRAVITY_M_S2 * math.sin(shoulder + q)
        )


# --- The wearer's control --------------------------------------------------------------
@dataclass(frozen=True)
class HumanControl:
    """The wearer's impedance, reflexes, strength and motor noise (config/twin.yaml's
    ``wearer`` block, sources there)."""

    stiffness_nm_per_rad: float
    damping_nm_s_per_rad: float
    reflex_stiffness_nm_per_rad: float
    reflex_damping_nm_s_per_rad: float
    reflex_delay_s: float
    strength_nm: float
    noise_cv: float = 0.0  # signal-dependent noise: its SD over the command
    noise_time_constant_s: float = 0.04

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"HumanControl.{name} must be finite and >= 0, got {value}")
        if not self.noise_time_constant_s > 0:
            raise ValueError("HumanControl.noise_time_constant_s must be positive")

    @classmethod
    def of(cls, twin: TwinParameters) -> HumanControl:
        def value(name: str) -> float:
            return twin.si("wearer", name)

        return cls(
            stiffness_nm_per_rad=value("stiffness"),
            damping_nm_s_per_rad=value("damping"),
            reflex_stiffness_nm_per_rad=value("reflex_stiffness"),
            reflex_damping_nm_s_per_rad=value("reflex_damping"),
            reflex_delay_s=value("reflex_delay"),
            strength_nm=value("strength"),
            noise_cv=value("motor_noise_cv") if twin.model.motor_noise else 0.0,
            noise_time_constant_s=value("motor_noise_time_constant"),
        )


def motor_noise(steps: int, dt_s: float, time_constant_s: float, seed: int) -> NDArray:
    """``steps`` samples of unit-SD noise: white Gaussian noise through two first-order
    low-pass filters of ``time_constant_s`` (the muscles' activation dynamics), scaled to
    unit standard deviation over the sequence; seeded, so a session reruns identically."""
    if steps < 1:
        return np.zeros(0)
    from scipy.signal import lfilter  # here: see IntendedMotion.of

    white = np.random.default_rng(seed).standard_normal(steps + 1000)  # 1 s to settle
    alpha = dt_s / (time_constant_s + dt_s)
    once = lfilter([alpha], [1.0, alpha - 1.0], white)
    twice = lfilter([alpha], [1.0, alpha - 1.0], once)[1000:]
    return twice / float(np.std(twice)) if np.std(twice) > 0 else twice


# The wearer's basis for the device's torque: Gaussian primitives tuned to the elbow angle
# (a smooth function of q, clipping included) and a linear velocity term, as the motor
# primitives of Thoroughman and Shadmehr (2000).
PRIMITIVE_CENTRES_RAD = tuple(np.linspace(0.0, 2.5, 11).tolist())
PRIMITIVE_WIDTH_RAD = 0.25
RIDGE = 1e-3  # a little shrinkage, so that primitives a movement never visited stay near 0


def assistance_features(q: NDArray[np.float64], dq: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 2 + primitives): the state the wearer's model of the device's torque is a
    function of: 1, dq, and a Gaussian of q around each centre."""
    q, dq = np.atleast_1d(np.asarray(q, float)), np.atleast_1d(np.asarray(dq, float))
    bumps = np.exp(-0.5 * ((q[:, None] - _CENTRES[None, :]) / PRIMITIVE_WIDTH_RAD) ** 2)
    return np.column_stack([np.ones_like(q), dq, bumps])


def _state_features(q: float, dq: float) -> NDArray[np.float64]:
    """``assistance_features`` of one state, (2 + primitives,): the same numbers, without
    the array set-up (the wearer asks once per physics step)."""
    features = np.empty(FEATURE_COUNT)
    features[0], features[1] = 1.0, dq
    features[2:] = np.exp(-0.5 * ((q - _CENTRES) / PRIMITIVE_WIDTH_RAD) ** 2)
    return features


_CENTRES = np.asarray(PRIMITIVE_CENTRES_RAD)
FEATURE_COUNT = 2 + len(PRIMITIVE_CENTRES_RAD)
ZERO_WEIGHTS = (0.0,) * FEATURE_COUNT


def fit_torque_field(
    q: NDArray[np.float64], dq: NDArray[np.float64], torque: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """The (ridge) least-squares weights of ``torque`` over the states, or None when too
    few finite samples."""
    features = assistance_features(q, dq)
    torque = np.asarray(torque, float)
    keep = np.all(np.isfinite(features), axis=1) & np.isfinite(torque)
    if keep.sum() < FEATURE_COUNT * 10:
        return None
    x, y = features[keep], torque[keep]
    gram = x.T @ x + RIDGE * len(y) * np.eye(FEATURE_COUNT)
    return np.linalg.solve(gram, x.T @ y)


@dataclass(frozen=True)
class Adaptation:
    """The two-state model's rates, per update (one update per movement)."""

    fast_retention: float
    fast_rate: float
    slow_retention: float
    slow_rate: float
    interval_s: float
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("fast_retention", "fast_rate", "slow_retention", "slow_rate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"Adaptation.{name} must lie within 0 .. 1")
        if not self.interval_s > 0:
            raise ValueError("Adaptation.interval_s must be positive")

    @classmethod
    def of(cls, twin: TwinParameters) -> Adaptation:
        return cls(
            fast_retention=twin.si("wearer", "adaptation_fast_retention"),
            fast_rate=twin.si("wearer", "adaptation_fast_rate"),
            slow_retention=twin.si("wearer", "adaptation_slow_retention"),
            slow_rate=twin.si("wearer", "adaptation_slow_rate"),
            interval_s=twin.si("wearer", "adaptation_interval"),
            enabled=twin.model.wearer_adaptation,
        )


@dataclass(frozen=True)
class AssistanceModel:
    """The wearer's expectation of the device's torque on the arm, A(q, dq) = w . phi,
    with w the sum of a fast and a slow process (Smith et al. 2006)."""

    fast: tuple[float, ...] = ZERO_WEIGHTS
    slow: tuple[float, ...] = ZERO_WEIGHTS

    def __post_init__(self) -> None:
        if len(self.fast) != FEATURE_COUNT or len(self.slow) != FEATURE_COUNT:
            raise ValueError(f"an assistance model has {FEATURE_COUNT} weights per process")

    @cached_property
    def weights(self) -> NDArray[np.float64]:
        weights = np.asarray(self.fast) + np.asarray(self.slow)
        weights.setflags(write=False)  # cached: shared by every call
        return weights

    def torque(self, q: float, dq: float) -> float:
        return float(_state_features(q, dq) @ self.weights)

    def updated(self, error_weights: NDArray[np.float64], rates: Adaptation) -> AssistanceModel:
        """One update of both processes by the error (the unexpected torque's fit)."""
        fast = rates.fast_retention * np.asarray(self.fast) + rates.fast_rate * error_weights
        slow = rates.slow_retention * np.asarray(self.slow) + rates.slow_rate * error_weights
        return AssistanceModel(tuple(map(float, fast)), tuple(map(float, slow)))

    def learned(
        self,
        q: NDArray[np.float64],
        dq: NDArray[np.float64],
        felt_torque: NDArray[np.float64],
        rates: Adaptation,
    ) -> AssistanceModel:
        """After one movement: the error is the fit of the felt torque minus what was
        expected over the states visited."""
        if not rates.enabled:
            return self
        expected = assistance_features(q, dq) @ self.weights
        error = fit_torque_field(q, dq, np.asarray(felt_torque, float) - expected)
        return self if error is None else self.updated(error, rates)


class Wearer:
    """The human's elbow torque for ``ElbowPlant``/``MotorEmulator`` (``HumanTorque``:
    called once per physics step with (t, q, dq) of the human elbow), recording what it
    did and felt. ``feel`` returns the torque the device exerts on the forearm now (the
    plant's cuff; None: nothing worn, nothing felt); the wearer learns from it alone."""

    def __init__(
        self,
        intent: IntendedMotion,
        dynamics: LimbDynamics,
        control: HumanControl,
        adaptation: Adaptation,
        assistance: AssistanceModel = AssistanceModel(),
        noise_seed: int = 0,
        timestep_s: float = 0.001,
    ) -> None:
        self.intent = intent
        self.dynamics = dynamics
        self.control = control
        self.adaptation = adaptation
        self.assistance = assistance
        self.feel: Callable[[], float] | None = None
        self._timestep_s = timestep_s
        self._delay_steps = max(0, round(control.reflex_delay_s / timestep_s))
        # Enough noise for the motion and a margin (a session may run a little longer).
        steps = round((intent.duration_s + 2.0) / timestep_s)
        self._noise = (
            motor_noise(steps, timestep_s, control.noise_time_constant_s, noise_seed)
            if control.noise_cv > 0
            else np.zeros(1)
        )
        self._rows: list[tuple[float, ...]] = []
        self._errors: list[tuple[float, float]] = []  # (q_i - q, dq_i - dq) per call
        self._movement_start = 0  # the first row of the current movement
        self._next_update_s = adaptation.interval_s

    def __call__(self, t: float, q: float, dq: float) -> float:
        c = self.control
        q_i, dq_i, ddq_i = self.intent.state(t)
        shoulder = self.intent.shoulder_at(t)
        feedforward = self.dynamics.torque(q_i, dq_i, ddq_i, shoulder) - self.assistance.torque(
            q_i, dq_i
        )
        error, rate_error = q_i - q, dq_i - dq
        self._errors.append((error, rate_error))
        delayed = (
            self._errors[-1 - self._delay_steps]
            if len(self._errors) > self._delay_steps
            else (0.0, 0.0)
        )
        command = (
            feedforward
            + c.stiffness_nm_per_rad * error
            + c.damping_nm_s_per_rad * rate_error
            + c.reflex_stiffness_nm_per_rad * delayed[0]
            + c.reflex_damping_nm_s_per_rad * delayed[1]
        )
        step = min(len(self._rows), len(self._noise) - 1)
        torque = command * (1.0 + c.noise_cv * float(self._noise[step]))
        torque = min(max(torque, -c.strength_nm), c.strength_nm)
        felt = self.feel() if self.feel is not None else math.nan
        self._rows.append((t, q_i, dq_i, q, dq, shoulder, torque, feedforward, felt))
        if self.feel is not None and t >= self._next_update_s:
            self._adapt()
            self._next_update_s += self.adaptation.interval_s
        return torque

    def _adapt(self) -> None:
        """One movement done: learn from what was felt at the states visited."""
        rows = np.asarray(self._rows[self._movement_start :], dtype=float)
        self._movement_start = len(self._rows)
        if rows.size:
            self.assistance = self.assistance.learned(
                rows[:, 3], rows[:, 4], rows[:, 8], self.adaptation
            )

    COLUMNS = (
        "t",
        "q_intended",
        "dq_intended",
        "q",
        "dq",
        "shoulder",
        "torque_human",
        "torque_feedforward",
        "torque_interaction",
    )

    def record(self) -> pd.DataFrame:
        """One row per physics step: t, q_intended, dq_intended, q, dq (the human elbow's,
        rad, rad/s), shoulder (rad), torque_human and its feedforward part, and the torque
        the device exerted on the arm as the wearer felt it (N m; NaN when not worn)."""
        return pd.DataFrame(
            np.asarray(self._rows, dtype=float).reshape(-1, len(self.COLUMNS)),
            columns=list(self.COLUMNS),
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
