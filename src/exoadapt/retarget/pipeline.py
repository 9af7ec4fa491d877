"""A MotionClip retargeted onto a person's model: joint angles, elbow angle and velocity.

1. Target skeleton: for a person of the cohort, their own (``synthetic.person_skeleton``);
   for anyone else, the neutral SMPL skeleton's rest directions (arms straightened) with the
   clip's median bone lengths.
2. Equations 1-4 (``directions.retarget``): keypoints to targets with the target's lengths,
   in MuJoCo's z-up frame. Both sides use straightened rest arms, so elbow flexion survives.
3. Equation 5 (``ik.solve_sequence``): per-frame IK on the person's MJCF model, weighted by
   keypoint confidence (below ``min_confidence``: weight 0), in two stages: the whole body,
   then the arms from the shoulders the first stage found (``arm_stage_targets``).
   Before that, a Savitzky-Golay filter takes the measurement jitter off the keypoints, its
   window (up to ``keypoint_window_s``) chosen per joint by Stein's unbiased risk estimate
   (``smooth_keypoints``). In the arm stage, frames where an arm looks stuck in the wrong
   basin (``StuckArm``) are solved again from several arm poses (``ik.Restarts``).
4. Elbow flexion per arm from the IK solution, resampled to ``rate_hz`` (linear
   interpolation, never across frames without a solution), and its velocity from a
   Savitzky-Golay derivative (``window_s``, ``polyorder``) over each run of valid samples.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.signal import savgol_filter

from exoadapt.catalogue.cohort import Person
from exoadapt.motion.clip import MotionClip
from exoadapt.motion.skeleton import (
    JOINT,
    JOINT_COUNT,
    JOINT_NAMES,
    Skeleton,
    bone_lengths,
    elbow_flexion,
    neutral_skeleton,
    straighten_arms,
)
from exoadapt.motion.synthetic import person_skeleton
from exoadapt.retarget.contract import SIDES
from exoadapt.retarget.directions import retarget
from exoadapt.retarget.ik import (
    IKResult,
    IKSettings,
    RestartGroup,
    Restarts,
    elbow_angles,
    site_ids,
    solve_sequence,
)
from exoadapt.retarget.model import (
    ANATOMICAL_OFFSET_RAD,
    ARM_MOTIONS,
    human_model_spec,
    model_xml,
    person_model_spec,
    to_zup,
)
from exoadapt.smoothing import noise_sigma, sure_savgol_many
from exoadapt.timeseries import runs

DEFAULT_BODY_MASS_KG = 70.0  # for recordings of unknown people: only the model's inertia uses it


@dataclass(frozen=True)
class RetargetSettings:
    rate_hz: float = 100.0
    min_confidence: float = 0.2
    keypoint_window_s: float = 1.0  # jitter filter: the longest window it may use (0: off)
    keypoint_polyorder: int = 2
    torso_hold_weight: float = 0.3  # second IK stage: weight holding the body where stage 1 put it
    # Arm stage's damping floor: its targets are consistent (a zero-residual fit), where the
    # IK's default floor only slows the last few millimetres (14 iterations a frame, not 5).
    arm_stage_damping: float = 1e-5
    restart_elbow_deg: float = 5.0  # arm stage: restart when the elbow disagrees by more
    restart_jump_mm: float = 5.0  # ... or the fit error jumps (see StuckArm)
    window_s: float = 0.07  # Savitzky-Golay window of the velocity
    polyorder: int = 2


@dataclass(frozen=True)
class Retargeted:
    """The contract of results/retarget/{source}/{clip}.*: IK at the clip's frames, and the
    elbow table at ``rate_hz``."""

    qpos: np.ndarray  # (T, nq) at the clip's frame rate
    fit_error_mm: np.ndarray  # (T,)
    fps: float
    times_s: np.ndarray  # (K,) resampled
    elbow_rad: np.ndarray  # (K, 2) right, left; NaN where no solution
    elbow_velocity_rad_s: np.ndarray  # (K, 2)
    joint_names: tuple[str, ...]
    model_xml: str


def target_skeleton(clip: MotionClip, person: Person | None) -> Skeleton:
    """The skeleton the clip is retargeted onto (see the module notes)."""
    if person is not None:
        return person_skeleton(person)
    template = straighten_arms(neutral_skeleton())
    measured = bone_lengths(clip.joints.astype(np.float64))
    if clip.confidence is not None:
        measured = np.where(clip.confidence > 0, measured, np.nan)
    lengths = np.nanmedian(measured, axis=0) if np.isfinite(measured).any() else None
    offsets = template.offsets.copy()
    for joint in range(1, JOINT_COUNT):
        rest = np.linalg.norm(offsets[joint])
        if lengths is not None and np.isfinite(lengths[joint]) and lengths[joint] > 1e-6:
            offsets[joint] *= lengths[joint] / rest
    return Skeleton(offsets=offsets)


def _resample(times: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation that leaves NaN wherever a neighbour is missing."""
    out = np.interp(grid, times, values)
    after = np.clip(np.searchsorted(times, grid), 1, len(times) - 1)
    missing = ~np.isfinite(values[after - 1]) | ~np.isfinite(values[after])
    out[missing] = np.nan
    return out


def _velocity(values: np.ndarray, rate_hz: float, window: int, polyorder: int) -> np.ndarray:
    velocity = np.full_like(values, np.nan)
    window = window if window % 2 else window + 1
    for start, stop in runs(np.isfinite(values)):
        if stop - start >= window:
            velocity[start:stop] = savgol_filter(
                values[start:stop], window, polyorder, deriv=1, delta=1.0 / rate_hz
            )
        elif stop - start >= 2:
            velocity[start:stop] = np.gradient(values[start:stop], 1.0 / rate_hz)
    return velocity


def keypoint_windows(fps: float, settings: RetargetSettings) -> tuple[int, ...]:
    """The candidate Savitzky-Golay windows (odd frame counts) up to keypoint_window_s."""
    longest = round(settings.keypoint_window_s * fps)
    shortest = (settings.keypoint_polyorder + 2) | 1  # the first odd window that smooths
    return tuple(range(shortest, longest + 1, 2))


def smooth_keypoints(joints: np.ndarray, fps: float, settings: RetargetSettings) -> np.ndarray:
    """The jitter filter: Savitzky-Golay over time on each run of frames where a joint is
    seen, the window per joint and run picked by SURE (``smoothing.sure_savgol``) from
    ``keypoint_windows``, the noise level estimated from the whole clip."""
    windows = keypoint_windows(fps, settings)
    if not windows:
        return joints
    try:
        sigma = noise_sigma(joints)
    except ValueError:  # too few frames in a row anywhere: nothing to smooth
        return joints
    smoothed = joints.copy()
    # The joints seen over the same frames are smoothed together (one filter call per
    # window for all of them); each still gets its own window.
    by_run: dict[tuple[int, int], list[int]] = {}
    for joint in range(joints.shape[1]):
        for start, stop in runs(np.isfinite(joints[:, joint]).all(axis=1)):
            if stop - start >= windows[0]:
                by_run.setdefault((start, stop), []).append(joint)
    for (start, stop), members in by_run.items():
        results = sure_savgol_many(
            [joints[start:stop, joint] for joint in members],
            sigma,
            windows,
            settings.keypoint_polyorder,
        )
        for joint, (values, _) in zip(members, results, strict=True):
            smoothed[start:stop, joint] = values
    return smoothed


ARM_PARTS = ("shoulder", "elbow", "wrist", "hand")


def site_positions(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """World positions (T, 24, 3) of the SMPL joint sites for each row of ``qpos``."""
    data = mujoco.MjData(model)
    sites = site_ids(model)
    positions = np.empty((len(qpos), len(sites), 3))
    for frame, row in enumerate(qpos):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        positions[frame] = data.site_xpos[sites]
    return positions


def fit_error_mm(positions: np.ndarray, targets: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted RMS distance (mm) per frame between model sites and targets (NaN: weight 0)."""
    weights = np.where(np.isfinite(targets).all(axis=-1), weights, 0.0)
    squared = np.nan_to_num(np.sum((positions - targets) ** 2, axis=-1))
    total = weights.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, 1000 * np.sqrt((weights * squared).sum(axis=1) / total), np.nan)


def arm_stage_targets(
    model: mujoco.MjModel,
    body: IKResult,
    targets: np.ndarray,
    weights: np.ndarray,
    settings: RetargetSettings,
) -> tuple[np.ndarray, np.ndarray]:
    """Targets and weights of the second IK stage.

    The whole-body fit cannot follow every source: the model's pelvis, hips and spine are
    rigid where a recording's (partly constructed) joints are not, and that compromise moves
    the shoulders and bends the elbows to reach the wrists. So the arm targets are moved to
    start at the shoulder the first stage found (keeping the recorded arm's shape), and the
    rest of the body is held, with a lighter weight, where the first stage put it.
    """
    fitted = site_positions(model, body.qpos)
    stage_targets, stage_weights = fitted.copy(), weights * settings.torso_hold_weight
    for side in SIDES:
        chain = [JOINT[f"{side}_{part}"] for part in ARM_PARTS]
        shift = fitted[:, chain[0]] - targets[:, chain[0]]
        stage_targets[:, chain] = targets[:, chain] + shift[:, None, :]
        stage_weights[:, chain] = weights[:, chain]
    return stage_targets, stage_weights


# Restart seeds of an arm, anatomical degrees (see model: abduction 0 = arm hanging):
# shoulder (flexion, abduction) spread over the reachable sphere, each with a slightly and a
# well bent elbow; collar, shoulder rotation, forearm and wrist at 0.
ARM_SEED_SHOULDER_DEG = (
    (0, 0),
    (60, 0),
    (120, 10),
    (170, 10),
    (45, 60),
    (-40, 10),
    (90, 90),
    (20, 130),
    (100, 120),
)
ARM_SEED_ELBOW_DEG = (20.0, 70.0)


def arm_restart_groups(model: mujoco.MjModel) -> tuple[RestartGroup, ...]:
    """One restart group per arm: its hinges from the collar to the wrist, judged by the
    elbow, wrist and hand sites, seeded with ARM_SEED_SHOULDER_DEG x ARM_SEED_ELBOW_DEG."""
    groups = []
    for side in SIDES:
        names = [f"{side}_{hinge}" for hinge in ARM_MOTIONS]
        addresses = np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
        seeds = []
        for flexion, abduction in ARM_SEED_SHOULDER_DEG:
            for elbow in ARM_SEED_ELBOW_DEG:
                anatomical = {
                    "shoulder_flexion": flexion,
                    "shoulder_abduction": abduction,
                    "elbow_flexion": elbow,
                }
                seeds.append(
                    [
                        np.radians(anatomical.get(hinge, 0.0))
                        - ANATOMICAL_OFFSET_RAD.get(name, 0.0)
                        for hinge, name in zip(ARM_MOTIONS, names, strict=True)
                    ]
                )
        sites = np.array([JOINT[f"{side}_{part}"] for part in ARM_PARTS[1:]])
        groups.append(RestartGroup(addresses=addresses, sites=sites, seeds=np.array(seeds)))
    return tuple(groups)


class StuckArm:
    """The suspect test of the arm stage's restarts: a frame is suspect when an arm's fitted
    elbow differs from the angle its (consistent) targets make, taken into the hinge's range,
    by more than ``elbow_tolerance_rad``, or when the fit error jumps above twice its median
    over the last ``window`` solved frames plus ``jump_m``."""

    def __init__(
        self,
        model: mujoco.MjModel,
        targets: np.ndarray,
        weights: np.ndarray,
        elbow_tolerance_rad: float,
        jump_m: float,
        window: int = 30,
    ) -> None:
        hinges = [model.joint(f"{side}_elbow_flexion").id for side in SIDES]
        self.addresses = [model.jnt_qposadr[hinge] for hinge in hinges]
        seen = [
            (weights[:, [JOINT[f"{side}_{part}"] for part in ARM_PARTS[:3]]] > 0).all(1)
            for side in SIDES
        ]
        self.target_elbows = np.stack(
            [
                np.where(
                    seen[k], np.clip(elbow_flexion(targets, side), *model.jnt_range[h]), np.nan
                )
                for k, (side, h) in enumerate(zip(SIDES, hinges, strict=True))
            ],
            axis=1,
        )
        self.elbow_tolerance_rad, self.jump_m, self.window = elbow_tolerance_rad, jump_m, window
        self.recent: list[float] = []

    def __call__(self, frame: int, qpos: np.ndarray, rms_m: float) -> bool:
        if not np.isfinite(rms_m):  # nothing seen: nothing to restart
            return False
        level = float(np.median(self.recent[-self.window :])) if self.recent else 0.0
        self.recent.append(rms_m)
        if rms_m > 2 * level + self.jump_m:
            return True
        disagreement = np.abs(qpos[self.addresses] - self.target_elbows[frame])
        return bool(np.any(disagreement > self.elbow_tolerance_rad))


def clip_model_xml(clip: MotionClip, person: Person | None) -> str:
    """The MJCF of the model ``clip`` is retargeted onto (see ``target_skeleton``)."""
    skeleton = target_skeleton(clip, person)
    if person is not None:
        return model_xml(person_model_spec(person, skeleton))
    return model_xml(human_model_spec(skeleton, DEFAULT_BODY_MASS_KG, "male", name="recording"))


def check_model_matches(
    model: mujoco.MjModel, skeleton: Skeleton, tolerance_m: float = 1e-5
) -> None:
    """Refuse a model whose bones are not the skeleton's (a model file of someone else)."""
    offsets = to_zup(skeleton.offsets)
    for joint in range(1, JOINT_COUNT):
        name = JOINT_NAMES[joint]
        gap = float(np.abs(model.body(name).pos - offsets[joint]).max())
        if gap > tolerance_m:
            raise ValueError(
                f"model {model.names[: model.names.index(0)].decode()!r}: body {name} sits "
                f"{gap * 1000:.1f} mm from the retargeting skeleton's {name}"
            )


def retarget_clip(
    clip: MotionClip,
    person: Person | None = None,
    settings: RetargetSettings = RetargetSettings(),
    ik_settings: IKSettings | None = None,
    xml: str | None = None,
) -> tuple[Retargeted, IKResult]:
    """``clip`` retargeted onto ``person``'s model (or, for a recording of someone not in
    the cohort, onto one with the clip's bone lengths). ``xml``: that model's MJCF as
    written to results/models/ (checked against the skeleton); built here when None."""
    skeleton = target_skeleton(clip, person)
    xml = clip_model_xml(clip, person) if xml is None else xml
    model = mujoco.MjModel.from_xml_string(xml)
    check_model_matches(model, skeleton)
    joints = smooth_keypoints(clip.joints.astype(np.float64), clip.fps, settings)
    targets = retarget(joints, straighten_arms(neutral_skeleton()), skeleton)
    weights = (
        np.ones(joints.shape[:2]) if clip.confidence is None else clip.confidence.astype(np.float64)
    )
    weights = np.where(weights >= settings.min_confidence, weights, 0.0)
    ik_settings = ik_settings or IKSettings()
    body = solve_sequence(model, None, targets, weights, settings=ik_settings)
    arm_targets, arm_weights = arm_stage_targets(model, body, targets, weights, settings)
    stuck = StuckArm(
        model,
        arm_targets,
        arm_weights,
        np.radians(settings.restart_elbow_deg),
        settings.restart_jump_mm / 1000.0,
    )
    result = solve_sequence(
        model,
        None,
        arm_targets,
        arm_weights,
        q0=body.qpos[0],
        settings=dataclasses.replace(ik_settings, damping=settings.arm_stage_damping),
        restarts=Restarts(groups=arm_restart_groups(model), suspect=stuck),
    )
    # The fit error reported is the final pose's against the keypoint targets themselves
    # (the second stage's own error is against shifted targets and would hide the torso's).
    errors = fit_error_mm(site_positions(model, result.qpos), targets, weights)
    result = dataclasses.replace(result, fit_error_mm=errors)
    solved = np.isfinite(errors)
    elbows = elbow_angles(model, result.qpos)
    elbows[~solved] = np.nan
    for column, side in enumerate(SIDES):  # an arm the source does not have is not solved
        chain = [f"{side}_{part}" for part in ("shoulder", "elbow", "wrist")]
        seen = (weights[:, [JOINT[name] for name in chain]] > 0).all(axis=1)
        elbows[~seen, column] = np.nan
    times = clip.times()
    grid = np.arange(0.0, times[-1] + 1e-9, 1.0 / settings.rate_hz)
    window = max(settings.polyorder + 2, round(settings.window_s * settings.rate_hz))
    resampled = np.stack([_resample(times, elbows[:, k], grid) for k in range(2)], axis=1)
    velocity = np.stack(
        [
            _velocity(resampled[:, k], settings.rate_hz, window, settings.polyorder)
            for k in range(2)
        ],
        axis=1,
    )
    names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt))
    return Retargeted(
        qpos=result.qpos,
        fit_error_mm=result.fit_error_mm,
        fps=clip.fps,
        times_s=grid,
        elbow_rad=resampled,
        elbow_velocity_rad_s=velocity,
        joint_names=names,
        model_xml=xml,
    ), result
