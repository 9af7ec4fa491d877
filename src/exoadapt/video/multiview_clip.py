"""A person triangulated across views (``exoadapt.video.multiview``) to a MotionClip
(SMPL-24, canonical frame), as ``exoadapt.video.to_smpl`` does for one view.

Steps (config video.multiview_settings and video.settings):
1. Outliers: a landmark farther from the median of its neighbours in time (``window_s``)
   than ``outlier_mad`` scaled median absolute deviations, and at least
   ``outlier_floor_m``, is dropped (a Hampel filter on the 3D point). Two-view points that
   two wrong detections agreed on are what it removes.
2. Gaps and smoothing in one step: each landmark is fitted by Savitzky-Golay on the frames
   it was triangulated in (``exoadapt.smoothing.savgol_with_gaps``: ``window_s``,
   ``polyorder``), which also fills its holes of at most ``max_gap_s`` (confidence
   halved). Linear interpolation first would let a bridged frame pull on its neighbours
   and, landmark by landmark, stretch the bones between them. A frame missing a landmark
   the SMPL joints need after that is not found. Without smoothing, holes are bridged
   linearly.
3. Up: the calibration world's axis nearest the person's median ankles-to-shoulders
   direction (labs calibrate with one axis vertical); the clip keeps the height above the
   calibrated floor and the path over it, turned to face +z in its first found frame.
4. Mapping to SMPL-24 (``exoadapt.video.blazepose``); a joint's confidence is its
   landmarks' triangulation confidence.

The clip's meta records the bone lengths' coefficient of variation over the found frames
(upper arm, forearm, thigh and shank per side): bones do not stretch, so a large one says
the reconstruction is poor.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exoadapt.errors import InputError
from exoadapt.motion.clip import ClipMeta, MotionClip
from exoadapt.motion.readers.common import CONSTRUCTED
from exoadapt.motion.skeleton import JOINT
from exoadapt.smoothing import savgol_with_gaps
from exoadapt.timeseries import runs
from exoadapt.video.blazepose import (
    LANDMARK,
    MEDIAPIPE_TO_YUP,
    SMPL_FROM_BLAZEPOSE,
)
from exoadapt.video.multiview import Reconstruction
from exoadapt.video.to_smpl import (
    BRIDGED_VISIBILITY_FACTOR,
    VideoSettings,
    canonical_smpl,
)

NEEDED_LANDMARKS = sorted({LANDMARK[n] for names in SMPL_FROM_BLAZEPOSE.values() for n in names})
BONES = {
    "left_upper_arm": ("left_shoulder", "left_elbow"),
    "left_forearm": ("left_elbow", "left_wrist"),
    "right_upper_arm": ("right_shoulder", "right_elbow"),
    "right_forearm": ("right_elbow", "right_wrist"),
    "left_thigh": ("left_hip", "left_knee"),
    "left_shank": ("left_knee", "left_ankle"),
    "right_thigh": ("right_hip", "right_knee"),
    "right_shank": ("right_knee", "right_ankle"),
}


@dataclass(frozen=True)
class TemporalSettings:
    window_s: float = 0.12  # the outlier filter's neighbourhood, each side
    outlier_mad: float = 3.0
    outlier_floor_m: float = 0.03

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.outlier_mad > 0 and self.outlier_floor_m >= 0):
            raise ValueError(f"bad temporal settings {self}")


def drop_outliers(points: np.ndarray, half_window: int, settings: TemporalSettings) -> np.ndarray:
    """(T, L) True where a landmark of ``points`` (T, L, 3) is an outlier in time: farther
    from the median of the ``half_window`` frames each side (itself included) than
    ``outlier_mad`` scaled median distances to it, and than ``outlier_floor_m``. Needs three
    known points in the window."""
    size = 2 * half_window + 1
    padded = np.pad(points, ((half_window, half_window), (0, 0), (0, 0)), constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(padded, size, axis=0)  # (T, L, 3, W)
    known = np.isfinite(windows).all(axis=2).sum(axis=-1)  # (T, L)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows: decided below
        centre = np.nanmedian(windows, axis=-1)  # (T, L, 3)
        spread = np.nanmedian(np.linalg.norm(windows - centre[..., None], axis=2), axis=-1)
    bound = np.maximum(settings.outlier_mad * 1.4826 * spread, settings.outlier_floor_m)
    distance = np.linalg.norm(points - centre, axis=-1)
    with np.errstate(invalid="ignore"):
        return (known >= 3) & np.isfinite(distance) & (distance > bound)


def bridge_landmarks(
    points: np.ndarray, confidence: np.ndarray, max_gap: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each landmark's gaps of at most ``max_gap`` frames inside its track, interpolated."""
    points, confidence = points.copy(), confidence.copy()
    for landmark in range(points.shape[1]):
        missing = ~np.isfinite(points[:, landmark]).all(axis=-1)
        for start, stop in runs(missing):
            if start == 0 or stop == len(missing) or stop - start > max_gap:
                continue
            before, after = start - 1, stop
            weights = ((np.arange(start, stop) - before) / (after - before))[:, None]
            points[start:stop, landmark] = (1 - weights) * points[before, landmark] + (
                weights * points[after, landmark]
            )
            confidence[start:stop, landmark] = BRIDGED_VISIBILITY_FACTOR * min(
                confidence[before, landmark], confidence[after, landmark]
            )
    return points, confidence


def clean_in_time(
    points: np.ndarray,
    confidence: np.ndarray,
    fps: float,
    temporal: TemporalSettings,
    settings: VideoSettings,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps 1 and 2 of the module doc on (T, L, 3) ``points`` and (T, L) ``confidence``:
    the points and confidence with outliers in time dropped, short gaps filled and the
    path smoothed, and the (T, L) outliers."""
    points = np.array(points, dtype=np.float64)
    confidence = np.array(confidence, dtype=np.float64)
    outliers = drop_outliers(points, max(1, round(temporal.window_s * fps)), temporal)
    points[outliers] = np.nan
    confidence[outliers] = 0.0
    max_gap = int(settings.max_gap_s * fps)
    bridged, confidence = bridge_landmarks(points, confidence, max_gap)
    if settings.smoothing == "savgol":
        window = max(settings.polyorder + 2, round(settings.window_s * fps))
        points = savgol_with_gaps(points, window // 2, settings.polyorder, max_gap)
    else:
        points = bridged
    confidence[~np.isfinite(points).all(axis=-1)] = 0.0
    return points, confidence, outliers


def up_rotation(points: np.ndarray, found: np.ndarray, source: str | Path) -> np.ndarray:
    """The proper rotation (3, 3) from the calibration's world to y up: its axis nearest
    the median direction from the ankles' midpoint to the shoulders' becomes +y."""
    shoulders = points[found][:, [LANDMARK["left_shoulder"], LANDMARK["right_shoulder"]]]
    ankles = points[found][:, [LANDMARK["left_ankle"], LANDMARK["right_ankle"]]]
    direction = np.median(shoulders.mean(axis=1) - ankles.mean(axis=1), axis=0)
    if not np.all(np.isfinite(direction)) or np.linalg.norm(direction) < 0.3:
        raise InputError(source, "no upright person: cannot tell which way is up")
    axis = int(np.argmax(np.abs(direction)))
    up = np.zeros(3)
    up[axis] = np.sign(direction[axis])
    other = np.eye(3)[(axis + 1) % 3]
    forward = np.cross(other, up)
    return np.stack([other, up, forward])  # rows: the new x, y, z in world coordinates


def bone_variation(joints: np.ndarray) -> dict[str, float]:
    """Coefficient of variation of each bone's length (BONES) over the frames it is known."""
    variation = {}
    for bone, (a, b) in BONES.items():
        lengths = np.linalg.norm(joints[:, JOINT[a]] - joints[:, JOINT[b]], axis=1)
        lengths = lengths[np.isfinite(lengths)]
        if len(lengths) >= 2:
            variation[bone] = round(float(np.std(lengths) / np.mean(lengths)), 4)
    return variation


def multiview_to_clip(
    person: Reconstruction,
    fps: float,
    settings: VideoSettings,
    temporal: TemporalSettings,
    *,
    source: str | Path,
    meta: ClipMeta,
) -> MotionClip:
    """The person as a MotionClip (module doc); ``meta``'s extra gains the steps' facts."""
    points, confidence, outliers = clean_in_time(
        person.points, person.confidence, fps, temporal, settings
    )
    found = np.isfinite(points[:, NEEDED_LANDMARKS]).all(axis=(1, 2))
    if found.mean() < settings.min_found_fraction:
        raise InputError(
            source,
            f"the person was reconstructed in only {found.mean():.0%} of the frames (at least "
            f"{settings.min_found_fraction:.0%} needed)",
        )
    points[~found] = np.nan
    rotation = up_rotation(points, found, source)
    # smpl_measurements reads MediaPipe's axes (y down, z away): y up, turned half round x.
    mediapipe = points @ rotation.T @ MEDIAPIPE_TO_YUP.T
    joints, joint_confidence, reference = canonical_smpl(mediapipe, confidence, found, source)
    long_gaps = [[start, stop] for start, stop in runs(~found)]
    extra = {
        **meta.extra,
        "found_fraction": round(float(found.mean()), 4),
        "long_gaps_frames": long_gaps,
        "outliers_dropped": int(outliers.sum()),
        "bone_length_cv": bone_variation(joints),
        "median_views": float(np.median(person.views_used[:, NEEDED_LANDMARKS])),
        "first_found_frame": reference,
        "up_axis_world": rotation[1].tolist(),
        "temporal": {
            "window_s": temporal.window_s,
            "outlier_mad": temporal.outlier_mad,
            "outlier_floor_m": temporal.outlier_floor_m,
        },
        "settings": {
            "max_gap_s": settings.max_gap_s,
            "smoothing": settings.smoothing,
            "window_s": settings.window_s,
            "polyorder": settings.polyorder,
        },
    }
    notes = (
        *meta.notes,
        "triangulated across calibrated views: positions in the calibration's world",
        f"constructed from landmarks (confidence {CONSTRUCTED}): pelvis, spine, neck, collars",
    )
    return MotionClip(
        joints=joints.astype(np.float32),
        fps=fps,
        meta=ClipMeta(
            source_format="multiview",
            performer=meta.performer,
            task=meta.task,
            source_file=meta.source_file,
            source_sha256=meta.source_sha256,
            source_units="m",
            notes=notes,
            extra=extra,
        ),
        confidence=joint_confidence.astype(np.float32),
    )
