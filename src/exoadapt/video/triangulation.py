"""Points seen by several calibrated cameras, back in 3D: weighted linear triangulation,
outlier views dropped, and the check that picks a calibration's reading by reprojection.

Triangulation is the direct linear transform over every view that saw the point: each
view adds two rows, ``x P3 - P1`` and ``y P3 - P2`` of its normalised camera ``[R | t]``
on OpenCV-undistorted coordinates, weighted by the detector's confidence, and the point is
the smallest right singular vector (Hartley and Zisserman, "Multiple View Geometry", 2nd
ed., section 12.2). OpenCV's own ``cv2.triangulatePoints`` takes two views only, hence
the few lines here, batched over points. A point with a view that reprojects farther than
``max_error_px`` loses the one view whose absence fits the rest best and is triangulated
again, while more than ``min_views`` remain (view dropping, as Pose2Sim does); one that
still does not fit is not triangulated. ``triangulate_track`` chooses a landmark's views
over a whole clip instead: where two pairs of views fit a frame equally, the path decides.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from exoadapt.errors import InputError
from exoadapt.video.calibration import CameraCalibration

MIN_VIEWS = 2


@dataclass(frozen=True)
class Triangulated:
    points: np.ndarray  # (N, 3) world, metres; NaN where fewer than min_views agreed
    used: np.ndarray  # (V, N) bool: the views each point was triangulated from
    errors_px: np.ndarray  # (V, N) reprojection error in each view that saw it (NaN: unseen)

    @property
    def views(self) -> np.ndarray:
        """(N,) how many views agreed on each point."""
        return self.used.sum(axis=0)

    def used_errors(self) -> np.ndarray:
        """The reprojection errors of the views each point was triangulated from."""
        return self.errors_px[self.used]


def _normalised(calibration: CameraCalibration, pixels: np.ndarray) -> np.ndarray:
    return np.stack(
        [camera.normalised(view) for camera, view in zip(calibration.cameras, pixels, strict=True)]
    )


def _dlt(extrinsics: np.ndarray, normalised: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(N, 3) points from (V, 3, 4) cameras, (V, N, 2) coordinates, (V, N) weights (0:
    unused); NaN where the system is degenerate."""
    x, y = normalised[..., 0], normalised[..., 1]
    rows_x = x[..., None] * extrinsics[:, None, 2, :] - extrinsics[:, None, 0, :]
    rows_y = y[..., None] * extrinsics[:, None, 2, :] - extrinsics[:, None, 1, :]
    rows = np.stack([rows_x, rows_y], axis=1) * weights[:, None, :, None]  # (V, 2, N, 4)
    system = np.nan_to_num(rows).transpose(2, 0, 1, 3).reshape(rows.shape[2], -1, 4)
    _, _, vt = np.linalg.svd(system)
    homogeneous = vt[:, -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        points = homogeneous[:, :3] / homogeneous[:, 3:]
    points[np.abs(homogeneous[:, 3]) < 1e-12] = np.nan
    return points


def reprojection_errors(
    calibration: CameraCalibration, points: np.ndarray, pixels: np.ndarray
) -> np.ndarray:
    """(V, N) pixel distance between each view's projection of ``points`` (N, 3) and its
    ``pixels`` (V, N, 2); NaN where either is missing."""
    errors = np.full(pixels.shape[:2], np.nan)
    finite = np.all(np.isfinite(points), axis=-1)
    for index, camera in enumerate(calibration.cameras):
        projected = np.full((len(points), 2), np.nan)
        projected[finite] = camera.project(points[finite])
        errors[index] = np.linalg.norm(projected - pixels[index], axis=-1)
    return errors


def triangulate(
    calibration: CameraCalibration,
    pixels: np.ndarray,
    weights: np.ndarray | None = None,
    max_error_px: float = np.inf,
    min_views: int = MIN_VIEWS,
) -> Triangulated:
    """Points from ``pixels`` (V, N, 2), view v by ``calibration.cameras[v]``; NaN pixels
    or weight 0: not seen. ``weights`` (V, N) default 1. Views past ``max_error_px`` are
    dropped one at a time, worst first (see the module doc)."""
    pixels = np.asarray(pixels, dtype=np.float64)
    views = len(calibration.cameras)
    if pixels.ndim != 3 or pixels.shape[0] != views or pixels.shape[2] != 2:
        raise ValueError(f"pixels need shape ({views}, N, 2), got {pixels.shape}")
    if min_views < MIN_VIEWS:
        raise ValueError(f"a point needs at least {MIN_VIEWS} views, not {min_views}")
    weights = np.ones(pixels.shape[:2]) if weights is None else np.asarray(weights, float)
    if weights.shape != pixels.shape[:2] or np.any(weights < 0):
        raise ValueError(f"weights need shape {pixels.shape[:2]} and no negative value")
    seen = np.all(np.isfinite(pixels), axis=-1) & (weights > 0) & np.isfinite(weights)
    normalised = _normalised(calibration, np.where(seen[..., None], pixels, 0.0))
    extrinsics = np.stack([camera.extrinsics for camera in calibration.cameras])
    used = seen.copy()
    points = np.full((pixels.shape[1], 3), np.nan)
    todo = used.sum(axis=0) >= min_views
    errors = np.full(pixels.shape[:2], np.nan)
    while todo.any():
        columns = np.flatnonzero(todo)
        w = np.where(used[:, columns], weights[:, columns], 0.0)
        points[columns] = _dlt(extrinsics, normalised[:, columns], w)
        errors[:, columns] = reprojection_errors(calibration, points[columns], pixels[:, columns])
        in_use = np.where(used[:, columns], errors[:, columns], -np.inf)
        too_far = in_use.max(axis=0) > max_error_px
        can_drop = used[:, columns].sum(axis=0) > min_views
        drop = too_far & can_drop
        if drop.any():
            # Leave out the view whose absence fits the others best: a bad view can pull
            # the point so that another view shows the largest error.
            dropping = columns[drop]
            worst_left = np.full((views, len(dropping)), np.inf)
            for view in range(views):
                keep = used[:, dropping].copy()
                keep[view] = False
                w = np.where(keep, weights[:, dropping], 0.0)
                trial = _dlt(extrinsics, normalised[:, dropping], w)
                trial_errors = reprojection_errors(calibration, trial, pixels[:, dropping])
                left = np.where(keep, trial_errors, -np.inf).max(axis=0)
                worst_left[view] = np.where(used[view, dropping], left, np.inf)
            used[np.argmin(worst_left, axis=0), dropping] = False
        # Past the bound with no view left to drop: not triangulated.
        failed = columns[too_far & ~can_drop]
        points[failed] = np.nan
        used[:, failed] = False
        todo = np.zeros_like(todo)
        todo[columns[drop]] = True
    points[used.sum(axis=0) < min_views] = np.nan
    used[:, np.isnan(points).any(axis=1)] = False
    errors = reprojection_errors(calibration, points, np.where(seen[..., None], pixels, np.nan))
    return Triangulated(points, used, errors)


@dataclass(frozen=True)
class ReadingCheck:
    interpretation: str
    median_error_px: float
    in_front: float  # the fraction of triangulated points in front of every camera
    points: int


def check_reading(
    reading: CameraCalibration, pixels: np.ndarray, weights: np.ndarray | None = None
) -> ReadingCheck:
    """How well points seen together (``pixels`` (V, N, 2), as ``triangulate`` takes them)
    fit ``reading``: the median reprojection error over every view used and the share of
    points in front of every camera."""
    result = triangulate(reading, pixels, weights)
    finite = np.all(np.isfinite(result.points), axis=1)
    if not finite.any():
        return ReadingCheck(reading.interpretation, np.inf, 0.0, 0)
    seen = result.points[finite]
    depths = np.stack([camera.to_camera(seen)[:, 2] for camera in reading.cameras])
    in_front = float(np.mean(np.all(depths > 0, axis=0)))
    median = float(np.median(result.used_errors()))
    return ReadingCheck(reading.interpretation, median, in_front, int(finite.sum()))


def best_reading(
    readings: Sequence[CameraCalibration],
    checks: Sequence[ReadingCheck],
    max_median_px: float = 20.0,
    min_in_front: float = 0.95,
) -> int:
    """The index of the reading to keep: of those with at least ``min_in_front`` of the
    points in front of every camera, the smallest median reprojection error (the first of
    equals). An ``InputError`` naming the file when none has a median within
    ``max_median_px``."""
    if not readings or len(readings) != len(checks):
        raise ValueError("one check per reading, at least one")
    source = readings[0].source
    kept = [(c.median_error_px, i) for i, c in enumerate(checks) if c.in_front >= min_in_front]
    if not kept:
        raise InputError(
            source,
            f"under no reading of its conventions are the observed points in front of every "
            f"camera ({', '.join(f'{c.interpretation}: {c.in_front:.0%}' for c in checks)})",
        )
    median, index = min(kept)
    if not median <= max_median_px:
        raise InputError(
            source,
            f"the calibration does not fit the videos: median reprojection error "
            f"{median:.1f} px at best ({readings[index].interpretation}), more than "
            f"{max_median_px:g} px",
        )
    return index


def choose_reading(
    readings: Sequence[CameraCalibration],
    pixels: np.ndarray,
    weights: np.ndarray | None = None,
    max_median_px: float = 20.0,
    min_in_front: float = 0.95,
) -> tuple[CameraCalibration, list[ReadingCheck]]:
    """The reading of a calibration's conventions that the observations ``pixels`` (V, N,
    2) of points seen together support (``best_reading``), and every reading's check."""
    if not readings:
        raise ValueError("no readings to choose from")
    checks = [check_reading(reading, pixels, weights) for reading in readings]
    return readings[best_reading(readings, checks, max_median_px, min_in_front)], checks


MAX_SUBSET_VIEWS = 8


def view_subsets(views: int, min_views: int) -> np.ndarray:
    """(K, V) every combination of at least ``min_views`` of ``views`` views, most first."""
    if views > MAX_SUBSET_VIEWS:
        raise ValueError(f"at most {MAX_SUBSET_VIEWS} views for the subset search, got {views}")
    codes = np.arange(2**views)
    subsets = ((codes[:, None] >> np.arange(views)) & 1).astype(bool)
    subsets = subsets[subsets.sum(axis=1) >= min_views]
    return subsets[np.argsort(-subsets.sum(axis=1), kind="stable")]


@dataclass(frozen=True)
class TrackSettings:
    """The costs with which ``triangulate_track`` weighs views against continuity."""

    step_scale_m: float  # a landmark's typical displacement between two frames
    view_cost: float = 1.0  # each view left out of a landmark's triangulation
    gap_cost: float = 4.0  # a frame in which the landmark is not triangulated
    jump_cost: float = 16.0  # the most a move between two frames costs


def triangulate_track(
    calibration: CameraCalibration,
    pixels: np.ndarray,
    weights: np.ndarray,
    max_error_px: float,
    min_views: int,
    costs: TrackSettings,
) -> Triangulated:
    """Landmarks over time from ``pixels`` (V, T, N, 2) and ``weights`` (V, T, N), each
    landmark's views chosen jointly over the frames. Per frame every subset of at least
    ``min_views`` of the views that saw it and that all reproject within ``max_error_px``
    is a candidate; the sequence of candidates (or of frames left out) that minimises
    ``view_cost`` per view left out plus ``gap_cost`` per frame left out plus the squared
    displacement between consecutive frames in units of ``step_scale_m`` (at most
    ``jump_cost``; across frames left out, from the last point) is kept (Viterbi).
    Where two pairs of views fit a frame equally (two wrong detections agree as well as two
    right ones), the one that continues the landmark's path wins. Arrays come back flat,
    (V, T * N), as ``triangulate`` gives them."""
    pixels = np.asarray(pixels, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    views, frames, count = pixels.shape[:3]
    flat_pixels = pixels.reshape(views, -1, 2)
    flat_weights = weights.reshape(views, -1)
    seen = np.all(np.isfinite(flat_pixels), axis=-1) & (flat_weights > 0)
    normalised = _normalised(calibration, np.where(seen[..., None], flat_pixels, 0.0))
    extrinsics = np.stack([camera.extrinsics for camera in calibration.cameras])
    subsets = view_subsets(views, min_views)
    candidates = np.full((len(subsets), frames * count, 3), np.nan)
    unary = np.full((len(subsets) + 1, frames * count), np.inf)
    unary[-1] = costs.gap_cost  # the last state: not triangulated
    for k, subset in enumerate(subsets):
        usable = np.all(seen[subset], axis=0)
        if not usable.any():
            continue
        columns = np.flatnonzero(usable)
        w = np.where(subset[:, None], flat_weights[:, columns], 0.0)
        points = _dlt(extrinsics, normalised[:, columns], w)
        errors = reprojection_errors(calibration, points, flat_pixels[:, columns])[subset]
        worst = errors.max(axis=0)
        fits = np.isfinite(points).all(axis=1) & (worst <= max_error_px)
        candidates[k, columns[fits]] = points[fits]
        mean_square = np.mean(np.square(errors[:, fits] / max_error_px), axis=0)
        unary[k, columns[fits]] = costs.view_cost * (views - subset.sum()) + mean_square
    candidates = candidates.reshape(len(subsets), frames, count, 3)
    unary = unary.reshape(len(subsets) + 1, frames, count)
    chosen = _viterbi(candidates, unary, costs.step_scale_m, costs.jump_cost)  # (T, N)
    used = np.zeros((views, frames, count), dtype=bool)
    points = np.full((frames, count, 3), np.nan)
    triangulated = chosen < len(subsets)
    t_index, n_index = np.nonzero(triangulated)
    states = chosen[triangulated]
    points[t_index, n_index] = candidates[states, t_index, n_index]
    used[:, t_index, n_index] = subsets[states].T
    flat_points = points.reshape(-1, 3)
    errors = reprojection_errors(
        calibration, flat_points, np.where(seen[..., None], flat_pixels, np.nan)
    )
    return Triangulated(flat_points, used.reshape(views, -1), errors)


def _viterbi(
    candidates: np.ndarray, unary: np.ndarray, step_scale_m: float, jump_cost: float
) -> np.ndarray:
    """(T, N) the cheapest state per frame and landmark, ``len(candidates)`` for none:
    ``candidates`` (K, T, N, 3) points, ``unary`` (K + 1, T, N) their costs and that of
    none. Moving costs the squared distance in units of ``step_scale_m`` per frame
    elapsed, at most ``jump_cost``; across frames left out the distance is from the last
    point (so leaving frames out does not make a jump free)."""
    k_count, frames, count = candidates.shape[:3]
    gap_cost = unary[-1]
    # States: K candidates, K "left out since candidate k", 1 "none yet".
    states = 2 * k_count + 1
    none_yet = 2 * k_count
    total = np.full((states, count), np.inf)
    total[:k_count] = unary[:k_count, 0]
    total[none_yet] = gap_cost[0]
    memory = np.full((k_count, count, 3), np.nan)  # the last point of each left-out state
    elapsed = np.zeros((k_count, count))
    back = np.zeros((frames, states, count), dtype=np.int16)  # 2 * 247 + 1 states at most
    back[0] = np.arange(states)[:, None]

    def move(origin: np.ndarray, target: np.ndarray, frames_apart: np.ndarray) -> np.ndarray:
        # (K_from, K_to, N) from (K_from, N, 3) to (K_to, N, 3)
        distance = np.linalg.norm(target[None] - origin[:, None], axis=-1)
        scaled = distance / (step_scale_m * frames_apart[:, None])
        return np.minimum(np.nan_to_num(np.square(scaled), nan=np.inf), jump_cost)

    for t in range(1, frames):
        previous, current = candidates[:, t - 1], candidates[:, t]
        from_candidate = total[:k_count, None] + move(previous, current, np.ones((k_count, count)))
        from_gap = total[k_count:none_yet, None] + move(memory, current, elapsed + 1)
        fresh = np.broadcast_to(total[none_yet], (1, k_count, count))  # nothing to jump from
        options = np.concatenate([from_candidate, from_gap, fresh])
        new_total = np.empty_like(total)
        back[t, :k_count] = np.argmin(options, axis=0)
        new_total[:k_count] = np.take_along_axis(options, back[t, :k_count][None], 0)[0]
        new_total[:k_count] += unary[:k_count, t]
        # Left out since k: just now (from candidate k) or for longer (keeps its memory).
        start = total[:k_count] <= total[k_count:none_yet]
        back[t, k_count:none_yet] = np.where(
            start, np.arange(k_count)[:, None], np.arange(k_count, none_yet)[:, None]
        )
        new_total[k_count:none_yet] = np.minimum(total[:k_count], total[k_count:none_yet])
        new_total[k_count:none_yet] += gap_cost[t]
        memory = np.where(start[..., None], previous, memory)
        elapsed = np.where(start, 1.0, elapsed + 1.0)
        back[t, none_yet] = none_yet
        new_total[none_yet] = total[none_yet] + gap_cost[t]
        total = new_total
    path = np.zeros((frames, count), dtype=np.int16)
    path[-1] = np.argmin(total, axis=0)
    for t in range(frames - 1, 0, -1):
        path[t - 1] = np.take_along_axis(back[t], path[t][None], axis=0)[0]
    return np.where(path < k_count, path, k_count)
