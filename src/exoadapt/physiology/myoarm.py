"""The elbow muscles of MyoArm (``myo-sim``) and static optimisation of their activations.

MyoArm (``myo_sim.build.compose.build_spec("myoarm_r")``) is MuJoCo's right arm with 63
Hill-type muscles. Only the elbow's flexors and extensors take part here
(``ELBOW_MUSCLES``: brachioradialis ``BRD`` first, as the paper measures it); the wrist and
finger muscles that also cross the elbow are left out, because a one-joint problem could
not balance the wrist torques they would make.

The model is sampled once on a grid of elbow angle and angular velocity, the other joints
at MyoArm's reference pose (arm hanging, forearm neutral): per muscle the flexion moment
arm ``r(q)`` (``-d length / d q``, positive for a flexor), the active tension at full
activation ``F0 FL(l) FV(v)`` (MuJoCo's muscle curves), the isometric force-length factor
``FL`` and the normalised fibre length and velocity the energy model needs. The tendon is
rigid in MuJoCo's muscle, so the fibre moves with the muscle-tendon unit.

Static optimisation, per sample: minimise ``sum a_i^2 + (reserve / reserve_nm)^2`` such that
``sum a_i r_i F_i + reserve = tau_human`` and ``0 <= a_i <= 1``. The reserve actuator covers
torque beyond the muscles' capacity and costs as much per ``reserve_nm`` as a muscle at full
activation (Crowninshield & Brand 1981 for the quadratic cost; the penalised reserve as in
OpenSim's static optimisation). The Lagrange conditions give ``a_i = clip(lambda c_i / 2,
0, 1)`` with ``c_i = r_i F_i`` and ``reserve = lambda reserve_nm^2 / 2``: the constraint is
monotone in ``lambda``, solved for every sample at once by bisection.

Passive muscle forces are left out: the twin's limb model has no passive joint torque, so
the human torque it records is all active (``exoadapt.twin.wearer``).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

ELBOW_JOINT = "elbow_flexion_r"
# Primary elbow flexors, then extensors (moment arms in MyoArm: BRD 14-89 mm, the
# largest of the flexors; the triceps heads 11-23 mm).
ELBOW_MUSCLES = ("BRD", "BIClong", "BICshort", "BRA", "PT", "TRIlong", "TRIlat", "TRImed", "ANC")
ANGLE_POINTS = 58  # 0 .. 2.27 rad in 0.04 rad steps
VELOCITY_LIMIT_RAD_S = 8.0  # beyond the fastest elbow motion of the study's tasks
VELOCITY_POINTS = 17  # 1 rad/s steps
BISECTION_STEPS = 60


@dataclass(frozen=True)
class ElbowMuscles:
    """MyoArm's elbow muscles tabulated over elbow angle (A) and velocity (V); M muscles."""

    names: tuple[str, ...]
    angle_rad: NDArray[np.float64]  # (A,) the elbow's range, 0 = extended
    velocity_rad_s: NDArray[np.float64]  # (V,) positive = flexing
    moment_arm_m: NDArray[np.float64]  # (A, M) flexion moment arm, positive for flexors
    active_force_n: NDArray[np.float64]  # (A, V, M) tension at full activation, >= 0
    force_length: NDArray[np.float64]  # (A, M) isometric active force-length factor, 0..1
    fibre_length: NDArray[np.float64]  # (A, M) normalised to the optimal length
    max_force_n: NDArray[np.float64]  # (M,) F0
    optimal_length_m: NDArray[np.float64]  # (M,) L0
    source: str

    def __post_init__(self) -> None:
        a, v, m = len(self.angle_rad), len(self.velocity_rad_s), len(self.names)
        if self.active_force_n.shape != (a, v, m) or self.moment_arm_m.shape != (a, m):
            raise ValueError("elbow muscle table arrays do not match its grid")

    def index(self, name: str) -> int:
        return self.names.index(name)

    def at(self, q_rad: NDArray[np.floating], dq_rad_s: NDArray[np.floating]) -> MusclePoint:
        """The table interpolated along a motion (angles clipped to the elbow's range)."""
        q = np.clip(np.asarray(q_rad, dtype=np.float64), self.angle_rad[0], self.angle_rad[-1])
        dq = np.clip(
            np.asarray(dq_rad_s, dtype=np.float64),
            self.velocity_rad_s[0],
            self.velocity_rad_s[-1],
        )
        i, wq = _cell(self.angle_rad, q)
        j, wv = _cell(self.velocity_rad_s, dq)

        def along_angle(table: NDArray[np.float64]) -> NDArray[np.float64]:
            return table[i] * (1.0 - wq)[:, None] + table[i + 1] * wq[:, None]

        force = (
            self.active_force_n[i, j] * ((1 - wq) * (1 - wv))[:, None]
            + self.active_force_n[i + 1, j] * (wq * (1 - wv))[:, None]
            + self.active_force_n[i, j + 1] * ((1 - wq) * wv)[:, None]
            + self.active_force_n[i + 1, j + 1] * (wq * wv)[:, None]
        )
        moment_arm = along_angle(self.moment_arm_m)
        return MusclePoint(
            moment_arm_m=moment_arm,
            active_force_n=force,
            force_length=along_angle(self.force_length),
            fibre_length=along_angle(self.fibre_length),
            # Rigid tendon: the fibre shortens as the muscle-tendon unit, -r dq (m/s).
            fibre_velocity_m_s=-moment_arm * dq[:, None],
        )


@dataclass(frozen=True)
class MusclePoint:
    """The elbow muscles along N samples of a motion: arrays (N, M)."""

    moment_arm_m: NDArray[np.float64]
    active_force_n: NDArray[np.float64]
    force_length: NDArray[np.float64]
    fibre_length: NDArray[np.float64]
    fibre_velocity_m_s: NDArray[np.float64]  # positive = lengthening

    @property
    def torque_capacity_nm(self) -> NDArray[np.float64]:
        """Flexion torque of each muscle at full activation (negative for extensors)."""
        return self.moment_arm_m * self.active_force_n


@dataclass(frozen=True)
class Activations:
    """Static optimisation's answer along N samples."""

    activation: NDArray[np.float64]  # (N, M), 0..1
    reserve_nm: NDArray[np.float64]  # (N,) torque the muscles could not give
    muscle_torque_nm: NDArray[np.float64]  # (N,) sum of the muscles' flexion torques


def _cell(grid: NDArray[np.float64], x: NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray]:
    """Lower grid index and the weight of the upper neighbour for each x (in range)."""
    i = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, len(grid) - 2)
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


@functools.cache
def elbow_muscles() -> ElbowMuscles:
    """MyoArm's elbow muscles, sampled once per process (about a second)."""
    import mujoco
    from myo_sim.build.compose import build_spec

    # myo-sim attaches its fragments with empty prefixes, which MuJoCo warns about, as a
    # Python warning and in a MUJOCO_LOG.TXT it would leave in the working directory.
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            model = build_spec("myoarm_r").compile()
    finally:
        mujoco.set_mju_user_warning(previous)
    data = mujoco.MjData(model)
    joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ELBOW_JOINT)
    dof, qpos_index = model.jnt_dofadr[joint], model.jnt_qposadr[joint]
    low, high = model.jnt_range[joint]
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name) for name in ELBOW_MUSCLES]
    if min(ids) < 0:
        raise RuntimeError(f"MyoArm lacks one of the elbow muscles {ELBOW_MUSCLES}")
    angles = np.linspace(low, high, ANGLE_POINTS)
    velocities = np.linspace(-VELOCITY_LIMIT_RAD_S, VELOCITY_LIMIT_RAD_S, VELOCITY_POINTS)
    gain = model.actuator_gainprm[ids]
    fibre_range = gain[:, :2]  # the normalised lengths at the ends of the length range
    length_range = model.actuator_lengthrange[ids]
    optimal = (length_range[:, 1] - length_range[:, 0]) / (fibre_range[:, 1] - fibre_range[:, 0])
    dense = np.zeros((model.nu, model.nv))

    def forward(q: float, dq: float, activation: float) -> None:
        data.qpos[:] = model.qpos0
        data.qpos[qpos_index] = q
        data.qvel[:] = 0.0
        data.qvel[dof] = dq
        data.act[:] = activation
        mujoco.mj_forward(model, data)

    moment = np.empty((ANGLE_POINTS, len(ids)))
    fibre = np.empty_like(moment)
    active = np.empty((ANGLE_POINTS, VELOCITY_POINTS, len(ids)))
    for a, q in enumerate(angles):
        forward(q, 0.0, 0.0)
        mujoco.mju_sparse2dense(
            dense, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
        )
        moment[a] = -dense[ids, dof]  # MuJoCo's muscle force is negative (it pulls)
        fibre[a] = fibre_range[:, 0] + (data.actuator_length[ids] - length_range[:, 0]) / optimal
        for v, dq in enumerate(velocities):
            forward(q, dq, 0.0)
            passive = data.actuator_force[ids].copy()
            forward(q, dq, 1.0)
            active[a, v] = np.maximum(passive - data.actuator_force[ids], 0.0)
    max_force = gain[:, 2]
    at_rest = int(np.argmin(np.abs(velocities)))
    return ElbowMuscles(
        names=ELBOW_MUSCLES,
        angle_rad=angles,
        velocity_rad_s=velocities,
        moment_arm_m=moment,
        active_force_n=active,
        force_length=active[:, at_rest] / max_force,
        fibre_length=fibre,
        max_force_n=max_force,
        optimal_length_m=optimal,
        source=f"myo-sim {_version('myo-sim')} myoarm_r, MuJoCo {mujoco.__version__}",
    )


def _version(package: str) -> str:
    from importlib.metadata import version

    return version(package)


def static_optimisation(
    torque_nm: NDArray[np.floating], capacity_nm: NDArray[np.floating], reserve_nm: float = 1.0
) -> Activations:
    """Activations that give ``torque_nm`` (N,) with muscles of ``capacity_nm`` (N, M) at
    least cost (module doc); exact to float precision."""
    tau = np.asarray(torque_nm, dtype=np.float64)
    c = np.asarray(capacity_nm, dtype=np.float64)
    if c.ndim != 2 or tau.shape != (len(c),):
        raise ValueError(f"torque {tau.shape} and capacity {c.shape} do not match")
    if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(c))):
        raise ValueError("torque and capacity must be finite")
    if not reserve_nm > 0:
        raise ValueError(f"reserve_nm must be positive, got {reserve_nm!r}")
    reserve_gain = reserve_nm**2 / 2.0

    def given(lam: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        a = np.clip(lam[:, None] * c / 2.0, 0.0, 1.0)
        return a, np.sum(a * c, axis=1) + lam * reserve_gain

    # The reserve alone meets the torque at lambda = tau / reserve_gain; muscles only add
    # to it, so the root lies between 0 and there.
    bound = tau / reserve_gain
    low, high = np.minimum(bound, 0.0), np.maximum(bound, 0.0)
    for _ in range(BISECTION_STEPS):
        middle = 0.5 * (low + high)
        _, made = given(middle)
        over = made > tau
        high = np.where(over, middle, high)
        low = np.where(over, low, middle)
    lam = 0.5 * (low + high)
    activation, _ = given(lam)
    muscle = np.sum(activation * c, axis=1)
    return Activations(activation=activation, reserve_nm=tau - muscle, muscle_torque_nm=muscle)


def activations_along(
    muscles: ElbowMuscles,
    q_rad: NDArray[np.floating],
    dq_rad_s: NDArray[np.floating],
    torque_nm: NDArray[np.floating],
    reserve_nm: float = 1.0,
) -> tuple[MusclePoint, Activations]:
    """Static optimisation along a motion: the muscles' state and their activations."""
    point = muscles.at(q_rad, dq_rad_s)
    return point, static_optimisation(torque_nm, point.torque_capacity_nm, reserve_nm)
