"""The synthetic motion library: task templates performed by simulated people.

A clip is made in three steps, each a pure function:

1. ``performed_angles``: the task's keyframes, perturbed per repetition by the person's
   variability, scaled by their amplitude about the template's mean pose, timed by their
   tempo, interpolated (minimum jerk or cubic spline), and kept inside their elbow range of
   motion. Both arms: the active one(s) follow the template, an idle arm hangs relaxed.
2. ``local_rotations``: anatomical angles to SMPL-24 local rotations.
3. ``forward_kinematics`` on the person's scaled skeleton, then measurement noise.

Known ground truth (the elbow flexion of both arms) goes into the clip, so later stages can
be checked against it. Every clip is labelled synthetic.

Angle conventions are those of config/tasks.yaml (see workflow/schemas/tasks.schema.yaml).
Built in the canonical SMPL frame (y up, x the subject's left, z forward): a shoulder's
anatomical zero hangs the arm straight down from the T-pose; flexion then swings it forward
(about x), abduction sideways (about z), internal rotation turns it about its long axis. The
elbow and wrist are hinges about the body's left-right axis in that hanging frame, so
elbow flexion is exactly the angle between the upper-arm and forearm vectors (the rest arms
are straightened, see skeleton.straighten_arms).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from exoadapt.anthropometry import arm_segments
from exoadapt.catalogue.cohort import Person
from exoadapt.catalogue.tasks import JOINTS, Task
from exoadapt.motion.clip import ClipMeta, MotionClip
from exoadapt.motion.rotations import axis_angle_to_matrix, axis_rotation, rotation_between
from exoadapt.motion.skeleton import (
    ARM_CHAIN,
    JOINT,
    JOINT_COUNT,
    Skeleton,
    forward_kinematics,
    scaled_skeleton,
    straighten_arms,
)

SIDES = ("right", "left")
ARM_JOINTS = tuple(joint for joint in JOINTS if not joint.startswith("spine"))
SPINE_JOINTS = ("spine1", "spine2", "spine3")
# The idle arm of a one-arm task hangs relaxed.
RELAXED_ARM = {"shoulder_abduction": 8.0, "elbow_flexion": 10.0}
ELBOW_FLOOR_DEG = 2.0  # a soft lower bound: elbows do not hyperextend here
ROM_SOFTNESS_DEG = 4.0  # how gently flexion approaches a person's limit
TEMPO_JITTER = 0.05  # clip-to-clip spread of tempo (fraction)
REST_BETWEEN_CLIPS_S = 0.5  # a still start, so every clip begins at rest on its first pose


@dataclass(frozen=True)
class SyntheticSettings:
    fps: float = 30.0
    measurement_noise: bool = True


@dataclass(frozen=True)
class PerformedAngles:
    """Anatomical angles (degrees) per frame: one dict per arm, and the spine."""

    times: np.ndarray
    arms: dict[str, dict[str, np.ndarray]]  # side -> joint -> (T,)
    spine: dict[str, np.ndarray]  # spine_flexion, spine_rotation -> (T,)
    active_sides: tuple[str, ...]


def clip_seed(seed: int, *labels: str) -> np.random.SeedSequence:
    """A random stream per clip from the one workflow seed and the clip's labels."""
    digest = hashlib.sha256("/".join(labels).encode()).digest()
    return np.random.SeedSequence([seed, *np.frombuffer(digest[:16], dtype="<u4")])


def performing_sides(task: Task, person: Person) -> tuple[str, ...]:
    """The arms used; one-arm tasks are authored right-handed and mirrored for left-handers."""
    if task.arms == "both":
        return SIDES
    if person.handedness == "left":
        return ("left",) if task.arms == "right" else ("right",)
    return (task.arms,)


def _soft_between(values: np.ndarray, low: float, high: float, width: float) -> np.ndarray:
    """Smoothly keep values above ``low`` and below ``high`` (softplus at both ends)."""
    values = low + width * np.logaddexp(0.0, (values - low) / width)
    return high - width * np.logaddexp(0.0, (high - values) / width)


def _keyframe_track(
    task: Task, joint: str, person: Person, repetitions_jitter: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Knot times (in repetitions) and values for one joint across all repetitions."""
    frames = task.template.keyframes
    values = np.array([frame.angle(joint) for frame in frames])
    mean = values.mean()
    values = mean + person.amplitude * (values - mean)
    phases = np.array([frame.at for frame in frames])
    repetitions = task.template.repetitions
    knots_t, knots_v = [], []
    for repetition in range(repetitions):
        last = repetition == repetitions - 1
        count = len(frames) if last else len(frames) - 1  # shared boundary keyframe
        knots_t.append(repetition + phases[:count])
        knots_v.append(values[:count] + repetitions_jitter[repetition, :count])
    return np.concatenate(knots_t), np.concatenate(knots_v)


def _interpolate(
    task: Task, knots_t: np.ndarray, knots_v: np.ndarray, phase: np.ndarray
) -> np.ndarray:
    """Values at ``phase`` (in repetitions) through the knots."""
    if task.template.interpolation == "spline":
        boundary = "periodic" if task.template.timing == "cyclic" else "clamped"
        if boundary == "periodic":
            knots_v = knots_v.copy()
            knots_v[-1] = knots_v[0]
        from scipy.interpolate import CubicSpline  # here: the sessions import this module too

        return CubicSpline(knots_t, knots_v, bc_type=boundary)(phase)
    # Minimum jerk from knot to knot: zero velocity and acceleration at every keyframe.
    segment = np.clip(np.searchsorted(knots_t, phase, side="right") - 1, 0, len(knots_t) - 2)
    start, end = knots_t[segment], knots_t[segment + 1]
    tau = np.clip((phase - start) / (end - start), 0.0, 1.0)
    blend = tau**3 * (10 - 15 * tau + 6 * tau**2)
    return knots_v[segment] + blend * (knots_v[segment + 1] - knots_v[segment])


def performed_angles(
    task: Task, person: Person, rng: np.random.Generator, fps: float
) -> PerformedAngles:
    """The person's performance of the task as joint angles per frame (degrees)."""
    template = task.template
    tempo = person.tempo * (1 + TEMPO_JITTER * rng.standard_normal())
    repetition_s = template.duration_s / tempo
    lag = template.left_arm_phase
    moving_s = repetition_s * (template.repetitions + lag)
    times = np.arange(round((REST_BETWEEN_CLIPS_S + moving_s) * fps) + 1) / fps
    phase = np.maximum(times - REST_BETWEEN_CLIPS_S, 0.0) / repetition_s

    frames = len(template.keyframes)
    # Keyframe perturbations per repetition, drawn separately for each arm and the spine.
    jitter = {
        (part, joint): person.variability_deg * rng.standard_normal((template.repetitions, frames))
        for part in (*SIDES, "spine")
        for joint in JOINTS
    }
    if template.timing == "cyclic":
        for values in jitter.values():  # each repetition closes on the next one's start
            values[:, -1] = np.roll(values[:, 0], -1)
            values[-1, -1] = values[-1, 0]

    def track(part: str, joint: str, at: np.ndarray) -> np.ndarray:
        knots_t, knots_v = _keyframe_track(task, joint, person, jitter[(part, joint)])
        at = np.clip(at, 0.0, template.repetitions)
        return _interpolate(task, knots_t, knots_v, at)

    active = performing_sides(task, person)
    arms: dict[str, dict[str, np.ndarray]] = {}
    for side in SIDES:
        if side not in active:
            arms[side] = {j: np.full_like(times, RELAXED_ARM.get(j, 0.0)) for j in ARM_JOINTS}
            continue
        shift = lag if (side == "left" and len(active) == 2) else 0.0
        arms[side] = {joint: track(side, joint, phase - shift) for joint in ARM_JOINTS}
    for side in SIDES:
        arms[side]["elbow_flexion"] = _soft_between(
            arms[side]["elbow_flexion"], ELBOW_FLOOR_DEG, person.elbow_rom_deg, ROM_SOFTNESS_DEG
        )
    spine = {j: track("spine", j, phase) for j in ("spine_flexion", "spine_rotation")}
    return PerformedAngles(times=times, arms=arms, spine=spine, active_sides=active)


def person_skeleton(person: Person) -> Skeleton:
    """The person's SMPL skeleton: stature-scaled, arm segments from de Leva, arms straight."""
    segments = arm_segments(person)
    return straighten_arms(
        scaled_skeleton(
            person.height_m,
            upper_arm_m=segments["upper_arm"].length_m,
            forearm_m=segments["forearm"].length_m,
            hand_m=segments["hand"].length_m,
        )
    )


def local_rotations(skeleton: Skeleton, angles: PerformedAngles) -> np.ndarray:
    """SMPL-24 local rotations (T, 24, 3, 3) for the performed angles."""
    frames = angles.times.shape[0]
    rotations = np.broadcast_to(np.eye(3), (frames, JOINT_COUNT, 3, 3)).copy()
    radians = np.deg2rad
    flexion = radians(angles.spine["spine_flexion"]) / len(SPINE_JOINTS)
    twist = radians(angles.spine["spine_rotation"]) / len(SPINE_JOINTS)
    for name in SPINE_JOINTS:
        rotations[:, JOINT[name]] = axis_rotation("y", twist) @ axis_rotation("x", flexion)
    down = np.array([0.0, -1.0, 0.0])
    for side in SIDES:
        shoulder, elbow, wrist, _ = ARM_CHAIN[side]
        arm = angles.arms[side]
        rest_direction = skeleton.offsets[elbow] / np.linalg.norm(skeleton.offsets[elbow])
        hang = rotation_between(rest_direction, down)  # T-pose arm -> hanging arm
        lateral = -1.0 if side == "right" else 1.0  # abduction turns the arm outwards
        medial = 1.0 if side == "right" else -1.0  # internal rotation turns it inwards
        rotations[:, shoulder] = (
            axis_rotation("x", -radians(arm["shoulder_flexion"]))
            @ axis_rotation("z", lateral * radians(arm["shoulder_abduction"]))
            @ axis_rotation("y", medial * radians(arm["shoulder_rotation"]))
            @ hang
        )
        # Hinges about the left-right axis of the hanging frame, expressed in the rest frame.
        elbow_hinge = hang.T @ axis_rotation("x", -radians(arm["elbow_flexion"])) @ hang
        pronation = axis_angle_to_matrix(
            np.outer(medial * radians(arm["forearm_pronation"]), rest_direction)
        )
        rotations[:, elbow] = elbow_hinge @ pronation
        rotations[:, wrist] = hang.T @ axis_rotation("x", -radians(arm["wrist_flexion"])) @ hang
    return rotations


def standing_root(skeleton: Skeleton, frames: int) -> np.ndarray:
    """Pelvis positions that put the soles on the floor (y = 0), at the origin."""
    rest = skeleton.rest_joints
    lowest = (
        rest[[JOINT["left_ankle"], JOINT["right_ankle"]], 1].min() - skeleton.sole_below_ankle_m
    )
    pelvis = rest[JOINT["pelvis"]] - np.array([rest[0, 0], lowest, rest[0, 2]])
    return np.broadcast_to(pelvis, (frames, 3)).copy()


def synthesize_clip(
    task: Task,
    person: Person,
    take: int,
    seed: int,
    settings: SyntheticSettings = SyntheticSettings(),
) -> tuple[MotionClip, np.ndarray]:
    """One clip of ``person`` performing ``task`` (take number ``take``).

    Returns the clip (with measurement noise if configured) and the noise-free joints.
    """
    rng = np.random.default_rng(clip_seed(seed, "synthetic", person.id, task.id, str(take)))
    angles = performed_angles(task, person, rng, settings.fps)
    skeleton = person_skeleton(person)
    clean = forward_kinematics(
        skeleton, local_rotations(skeleton, angles), standing_root(skeleton, len(angles.times))
    )
    noise_mm = person.noise_mm if settings.measurement_noise else 0.0
    joints = clean + rng.standard_normal(clean.shape) * (noise_mm / 1000.0)
    truth = np.stack([angles.arms[side]["elbow_flexion"] for side in SIDES], axis=1)
    meta = ClipMeta(
        source_format="synthetic",
        performer=person.id,
        task=task.id,
        source_units="m",
        synthetic=True,
        ground_truth={
            "elbow_flexion_deg": "elbow flexion in degrees, columns right, left; 0 = straight; "
            "the angle the synthetic library imposed (noise-free)"
        },
        notes=(
            "synthetic: generated from the task template and the person's style",
            f"measurement noise: Gaussian, {noise_mm:g} mm per coordinate",
        ),
        extra={
            "take": take,
            "arms_performed": list(angles.active_sides),
            "noise_mm": noise_mm,
            "seed": seed,
            "template_repetitions": task.template.repetitions,
        },
    )
    clip = MotionClip(
        joints=joints.astype(np.float32),
        fps=settings.fps,
        meta=meta,
        confidence=np.ones(joints.shape[:2], dtype=np.float32),
        truth={"elbow_flexion_deg": truth.astype(np.float32)},
    )
    return clip, clean
