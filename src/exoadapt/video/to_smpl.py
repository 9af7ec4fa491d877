"""Video landmarks of the followed person to a MotionClip (SMPL-24, canonical frame).

Steps, each documented with its parameters (config video.settings):
1. Times: the container's timestamps; a clip with irregular frame times is resampled onto a
   uniform grid at the container's frame rate.
2. Gaps: frames where the person was not found are bridged by linear interpolation when the
   gap is at most ``max_gap_s``; longer gaps stay empty (NaN, confidence 0) and are listed
   in the metadata.
3. Smoothing: a Savitzky-Golay filter (``window_s``, ``polyorder``) over each run of frames
   with landmarks, on the world coordinates.
4. Mapping: BlazePose landmarks to SMPL-24 (exoadapt.video.blazepose); confidence of a
   measured joint is its landmark visibility, constructed joints get 0.3.

MediaPipe world landmarks are centred on the hips in every frame, so the clip has no global
translation: the pelvis stays near the origin.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from exoadapt.errors import InputError
from exoadapt.motion.clip import ClipMeta, MotionClip, portable_path
from exoadapt.motion.readers.common import CONSTRUCTED, canonicalise, complete_smpl
from exoadapt.motion.skeleton import JOINT
from exoadapt.timeseries import runs
from exoadapt.video.blazepose import SMPL_FROM_BLAZEPOSE, smpl_measurements
from exoadapt.video.landmarks import VideoLandmarks

BRIDGED_VISIBILITY_FACTOR = 0.5  # interpolated frames are less certain than observed ones


@dataclass(frozen=True)
class VideoSettings:
    max_gap_s: float = 0.25
    smoothing: str = "savgol"  # or "none"
    window_s: float = 0.23
    polyorder: int = 2
    min_found_fraction: float = 0.1  # below this, the video is refused

    def to_params(self) -> dict:
        """Plain values for a rule's params (Snakemake records only built-in types)."""
        return dict(self.__dict__)


def uniform_times(timestamps: np.ndarray, fps: float) -> tuple[np.ndarray, bool]:
    """The uniform grid at ``fps`` over the clip's duration, and whether the frames already
    lie on it (then the grid is one point per frame)."""
    frames = round((timestamps[-1] - timestamps[0]) * fps) + 1
    grid = timestamps[0] + np.arange(frames) / fps
    regular = frames == len(timestamps) and np.max(np.abs(timestamps - grid)) <= 0.25 / fps
    return grid, bool(regular)


def resample(values: np.ndarray, times: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of (T, ...) values onto ``grid`` (NaN propagates)."""
    flat = values.reshape(len(times), -1)
    out = np.stack([np.interp(grid, times, column) for column in flat.T], axis=1)
    return out.reshape((len(grid), *values.shape[1:]))


def bridge_gaps(
    world: np.ndarray, visibility: np.ndarray, found: np.ndarray, max_gap: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[list[int]]]:
    """Interpolate gaps of at most ``max_gap`` frames between found frames; list the others."""
    world, visibility, found = world.copy(), visibility.copy(), found.copy()
    long_gaps = []
    for start, stop in runs(~found):
        inside = start > 0 and stop < len(found)
        if inside and stop - start <= max_gap:
            before, after = start - 1, stop
            weights = (np.arange(start, stop) - before) / (after - before)
            weights = weights[:, None, None]
            world[start:stop] = (1 - weights) * world[before] + weights * world[after]
            visibility[start:stop] = BRIDGED_VISIBILITY_FACTOR * np.minimum(
                visibility[before], visibility[after]
            )
            found[start:stop] = True
        else:
            long_gaps.append([start, stop])
    return world, visibility, found, long_gaps


def smooth(world: np.ndarray, found: np.ndarray, window: int, polyorder: int) -> np.ndarray:
    """Savitzky-Golay over each run of found frames long enough for the window."""
    world = world.copy()
    window = window if window % 2 == 1 else window + 1
    for start, stop in runs(found):
        if stop - start >= window:
            world[start:stop] = savgol_filter(world[start:stop], window, polyorder, axis=0)
    return world


def canonical_smpl(
    world: np.ndarray, visibility: np.ndarray, found: np.ndarray, source: str | Path
) -> tuple[np.ndarray, np.ndarray, int]:
    """SMPL-24 joints (T, 24, 3) in the canonical frame and their confidence (T, 24) from
    BlazePose landmarks in MediaPipe's axes (T, 33, 3) with their visibility or confidence
    (T, 33), NaN and 0 outside the ``found`` frames; and the first found frame, whose
    heading sets the frame."""
    positions, seen = smpl_measurements(world, visibility)
    joints, confidence = complete_smpl(positions, len(world))
    for joint in SMPL_FROM_BLAZEPOSE:
        confidence[:, JOINT[joint]] *= np.clip(np.nan_to_num(seen[joint]), 0.0, 1.0)
    confidence[~found] = 0.0
    joints[~found] = np.nan
    reference = int(np.flatnonzero(found)[0])
    return canonicalise(joints, reference, source), confidence, reference


def landmarks_to_clip(
    landmarks: VideoLandmarks,
    settings: VideoSettings,
    *,
    source: str | Path,
    task: str | None = None,
    performer: str = "",
) -> MotionClip:
    video = landmarks.meta.get("video", {})
    fps = float(video.get("fps", 0.0))
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(source, f"missing or invalid frame rate ({fps})", "meta.video.fps")
    found = landmarks.found.copy()
    if found.mean() < settings.min_found_fraction:
        raise InputError(
            source,
            f"the person was found in only {found.mean():.0%} of the "
            f"frames (at least {settings.min_found_fraction:.0%} needed)",
        )
    world, visibility = landmarks.world.astype(np.float64), landmarks.visibility.astype(float)
    times = landmarks.timestamps_s
    grid, regular = uniform_times(times, fps)
    if not regular:
        # Interpolate only between found frames (NaN in either neighbour propagates), and
        # only near a delivered frame: grid points inside a run of dropped frames become a
        # gap, bridged or not by the gap rule below like any other.
        world, visibility = resample(world, times, grid), resample(visibility, times, grid)
        after = np.clip(np.searchsorted(times, grid), 1, len(times) - 1)
        nearest = np.minimum(np.abs(grid - times[after - 1]), np.abs(times[after] - grid))
        world[nearest > 0.75 / fps] = np.nan
        found = np.isfinite(world).all(axis=(1, 2))
    world, visibility, found, long_gaps = bridge_gaps(
        world, visibility, found, max_gap=int(np.floor(settings.max_gap_s * fps))
    )
    if settings.smoothing == "savgol":
        window = max(settings.polyorder + 2, round(settings.window_s * fps))
        world = smooth(world, found, window, settings.polyorder)
    world[~found] = np.nan

    joints, confidence, reference = canonical_smpl(world, visibility, found, source)

    meta = landmarks.meta
    clip_meta = ClipMeta(
        source_format="video",
        performer=performer,
        task=task,
        source_file=portable_path(video["path"]) if video.get("path") else "",
        source_sha256=video.get("sha256", ""),
        source_units="m",
        notes=(
            "MediaPipe BlazePose world landmarks (hip-centred): no global translation",
            f"constructed from landmarks (confidence {CONSTRUCTED}): pelvis, spine, neck, collars",
            "resampled onto a uniform time grid" if not regular else "container times uniform",
        ),
        extra={
            "estimator": meta.get("estimator", {}),
            "chosen_track": meta.get("chosen_track_id"),
            "video": {k: video[k] for k in ("codec", "width", "height", "fps") if k in video},
            "found_fraction": round(float(landmarks.found.mean()), 4),
            "long_gaps_frames": long_gaps,
            "settings": {
                "max_gap_s": settings.max_gap_s,
                "smoothing": settings.smoothing,
                "window_s": settings.window_s,
                "polyorder": settings.polyorder,
            },
            "first_found_frame": reference,
        },
    )
    return MotionClip(
        joints=joints.astype(np.float32),
        fps=fps,
        meta=clip_meta,
        confidence=confidence.astype(np.float32),
    )
