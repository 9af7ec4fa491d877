"""Synchronised calibrated views of a recording to each person's 3D landmarks.

Each view's video goes through the pose estimator once (``estimate --people``: every
person it tracks, 2D landmarks in pixels with their visibility). Then:

1. Association across views, track by track. For two tracks of two views the affinity is
   the median symmetric epipolar distance of their landmarks over the frames both saw
   (landmarks of visibility ``min_visibility`` or more), as a fraction of the first track's
   median box height, so it does not depend on the image size. Pairs are linked from the
   closest up (union-find) while closer than ``max_epipolar_fraction``, never putting two
   tracks of one view that overlap in time into one person; a person is a group seen in at
   least two views. People are numbered by the frames they were seen in, most first.
2. The calibration's reading (``exoadapt.video.calibration``): association needs the
   cameras' geometry, so every reading associates the people itself, and the one whose
   people reproject best, in front of every camera, is kept
   (``exoadapt.video.triangulation.best_reading``).
3. Sides: per frame, the combination of views whose left and right are exchanged that
   reprojects best (BlazePose mislabels the sides of a person seen from behind).
4. Triangulation per landmark from the views that saw it, weighted by the visibility.
   Every subset of at least ``min_views`` views that all reproject within
   ``max_reprojection_px`` is a candidate, and the candidates are chosen jointly over the
   clip (``triangulate_track``): fewer views, frames left out and jumps between frames
   cost. Two views always agree up to the epipolar error, so in a frame that only two
   pairs of views fit (one of them a view whose detection drifted onto the other person),
   continuity is what tells them apart. ``selection: per_frame`` drops the worst view
   frame by frame instead (``triangulate``).

The result keeps, per landmark and frame, the views used and their reprojection errors;
its confidence is the mean visibility of the views used, times the share of the views
that agreed, times ``1 - rms error / max_reprojection_px``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from exoadapt.errors import InputError
from exoadapt.video.blazepose import LANDMARK, LANDMARK_NAMES
from exoadapt.video.calibration import Camera, CameraCalibration
from exoadapt.video.landmarks import BLAZEPOSE_LANDMARKS, PeopleLandmarks
from exoadapt.video.triangulation import (
    MAX_SUBSET_VIEWS,
    ReadingCheck,
    TrackSettings,
    best_reading,
    check_reading,
    triangulate,
    triangulate_track,
)

# Landmarks that associate and that check the calibration: the body's, not the face's
# (ten face landmarks within a few centimetres would outweigh the limbs).
BODY_LANDMARKS = (0, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28)
MAX_MIRROR_SEARCH_VIEWS = 8
# Each landmark's mirror image (left <-> right): BlazePose sometimes labels a person's sides
# the other way round in one view, a person seen from behind most of all.
MIRRORED = tuple(
    LANDMARK[name.replace("left", "@").replace("right", "left").replace("@", "right")]
    for name in LANDMARK_NAMES
)


@dataclass(frozen=True)
class MultiviewSettings:
    max_epipolar_fraction: float = 0.08  # of the track's box height, to link two tracks
    min_common_frames: int = 10  # frames two tracks must share to be compared
    min_visibility: float = 0.5  # landmarks that take part in association
    max_reprojection_px: float = 15.0  # a view farther off is dropped from a landmark
    max_median_reprojection_px: float = 20.0  # the calibration must fit at least this well
    min_views: int = 2
    # How a landmark's views are chosen: "in_time", jointly over the clip
    # (triangulation.triangulate_track, the costs below), or "per_frame", the worst view
    # dropped while one is past max_reprojection_px (triangulation.triangulate).
    selection: str = "in_time"
    # The step scale: a landmark's displacement between frames at this speed costs 1. An
    # assumption, not a measurement: arms move at metres per second, and a point from two
    # views moves a few centimetres a frame with the detector's noise alone.
    step_speed_m_s: float = 3.0
    view_cost: float = 1.0  # a view left out
    gap_cost: float = 4.0  # a frame left out: as much as 4 views, or a 2-step-scale move
    jump_cost: float = 16.0  # the most a move costs: leaving 4 frames out is as dear

    def __post_init__(self) -> None:
        if not (self.max_epipolar_fraction > 0 and self.max_reprojection_px > 0):
            raise ValueError(f"bounds must be positive: {self}")
        if self.min_views < 2 or self.min_common_frames < 1:
            raise ValueError(f"min_views >= 2 and min_common_frames >= 1: {self}")
        if not 0 <= self.min_visibility < 1:
            raise ValueError(f"min_visibility must be in [0, 1): {self}")
        if self.selection not in ("in_time", "per_frame"):
            raise ValueError(f"selection must be in_time or per_frame: {self}")
        costs = (self.step_speed_m_s, self.view_cost, self.gap_cost, self.jump_cost)
        if not all(np.isfinite(c) and c > 0 for c in costs):
            raise ValueError(f"the selection's speed and costs must be positive: {self}")


@dataclass(frozen=True)
class View:
    """One camera's video, estimated: its people in pixels."""

    source: str  # the people file (or video) the view came from, for messages
    camera: str  # its name in the calibration
    people: PeopleLandmarks

    @property
    def size(self) -> tuple[int, int]:
        video = self.people.meta.get("video", {})
        return int(video.get("width", 0)), int(video.get("height", 0))

    def pixels(self) -> np.ndarray:
        """(P, T, 33, 2) image landmarks in pixels, NaN where a person was not found."""
        width, height = self.size
        return self.people.image[..., :2].astype(np.float64) * np.array([width, height])

    def box_heights(self) -> np.ndarray:
        """(P,) each person's median box height in pixels."""
        box = self.people.box.astype(np.float64)
        return np.nanmedian(box[..., 3] - box[..., 1], axis=1) * self.size[1]


@dataclass(frozen=True)
class Person:
    """One person across views: per view the indices of its tracks (in the view's people)."""

    tracks: tuple[tuple[int, ...], ...]

    def views(self) -> int:
        return sum(1 for members in self.tracks if members)


@dataclass(frozen=True)
class Reconstruction:
    """One person's landmarks over the recording, in the calibration's world (metres)."""

    points: np.ndarray  # (T, 33, 3), NaN where fewer than min_views agreed
    used: np.ndarray  # (V, T, 33) the views each landmark was triangulated from
    errors_px: np.ndarray  # (V, T, 33) reprojection error in each view that saw it
    confidence: np.ndarray  # (T, 33) in [0, 1]
    tracks: tuple[tuple[int, ...], ...]  # per view the estimator's track ids

    @property
    def views_used(self) -> np.ndarray:
        """(T, 33) how many views agreed on each landmark."""
        return self.used.sum(axis=0)

    def used_errors(self, landmarks: Sequence[int] = BODY_LANDMARKS) -> np.ndarray:
        """The reprojection errors (px) of ``landmarks`` in the views they were
        triangulated from."""
        chosen = list(landmarks)
        return self.errors_px[:, :, chosen][self.used[:, :, chosen]]


@dataclass(frozen=True)
class Multiview:
    calibration: CameraCalibration  # the reading kept, the views' cameras in order
    reading_checks: tuple[ReadingCheck, ...]
    people: tuple[Reconstruction, ...]
    timestamps_s: np.ndarray
    fps: float
    affinities: tuple[dict[str, object], ...]  # every pair of tracks compared


def check_views(views: Sequence[View], calibration: CameraCalibration) -> float:
    """The views' common frame rate; an InputError naming the file of a view that does not
    fit the others or its camera (frame count, frame rate, image size)."""
    if len(views) < 2:
        raise InputError(calibration.source, f"multi-view needs at least 2 views, got {len(views)}")
    cameras = {camera.name: camera for camera in calibration.cameras}
    first = views[0]
    frames, fps = first.people.timestamps_s.shape[0], float(first.people.meta["video"]["fps"])
    for view in views:
        camera = cameras.get(view.camera)
        if camera is None:
            raise InputError(
                calibration.source, f"no camera {view.camera!r} (it has {list(cameras)})"
            )
        if view.size != (camera.width, camera.height):
            raise InputError(
                view.source,
                f"{view.size[0]} x {view.size[1]} pixels, camera {view.camera} of "
                f"{calibration.source} is calibrated at {camera.width} x {camera.height}",
            )
        count = view.people.timestamps_s.shape[0]
        rate = float(view.people.meta["video"]["fps"])
        if count != frames:
            raise InputError(
                view.source,
                f"{count} frames, {first.source} has {frames}: the views do not line up "
                "(trim them, or say how they do with offsets_frames)",
            )
        if abs(rate - fps) > 1e-3 * fps:
            raise InputError(view.source, f"{rate:g} frames/s, {first.source} has {fps:g}")
    return fps


def _essential(a: Camera, b: Camera) -> np.ndarray:
    """E with x_b^T E x_a = 0 for normalised coordinates of one point in views a and b."""
    rotation = b.rotation @ a.rotation.T
    t = b.translation - rotation @ a.translation
    cross = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return cross @ rotation


def epipolar_distance_px(
    a: Camera, b: Camera, pixels_a: np.ndarray, pixels_b: np.ndarray
) -> np.ndarray:
    """Symmetric epipolar distance (N,) of matched pixels (N, 2) in views a and b, in
    pixels of a (normalised distances times a's focal length)."""
    essential = _essential(a, b)
    ha = np.column_stack([a.normalised(pixels_a), np.ones(len(pixels_a))])
    hb = np.column_stack([b.normalised(pixels_b), np.ones(len(pixels_b))])
    lines_b, lines_a = ha @ essential.T, hb @ essential
    residual = np.abs(np.sum(hb * lines_b, axis=1))
    distance = 0.5 * (
        residual / np.linalg.norm(lines_b[:, :2], axis=1)
        + residual / np.linalg.norm(lines_a[:, :2], axis=1)
    )
    return distance * a.matrix[0, 0]


def _overlap(view: View, i: int, j: int) -> bool:
    found = view.people.source_pass != 0
    return bool(np.any(found[i] & found[j]))


def associate(
    views: Sequence[View], calibration: CameraCalibration, settings: MultiviewSettings
) -> tuple[list[Person], list[dict[str, object]]]:
    """The people seen in at least two views (see the module doc), and every compared pair
    of tracks with its affinity."""
    cameras = [calibration.subset([view.camera]).cameras[0] for view in views]
    pixels = [view.pixels()[:, :, BODY_LANDMARKS] for view in views]
    visible = [
        np.nan_to_num(view.people.visibility[:, :, BODY_LANDMARKS]) >= settings.min_visibility
        for view in views
    ]
    heights = [view.box_heights() for view in views]
    pairs, affinities = [], []
    for a in range(len(views)):
        for b in range(a + 1, len(views)):
            for i in range(views[a].people.people):
                for j in range(views[b].people.people):
                    both = (
                        visible[a][i]
                        & visible[b][j]
                        & np.isfinite(pixels[a][i]).all(-1)
                        & np.isfinite(pixels[b][j]).all(-1)
                    )
                    frames = int(both.any(axis=1).sum())
                    ids = (views[a].people.track_ids[i], views[b].people.track_ids[j])
                    record = {
                        "views": [views[a].camera, views[b].camera],
                        "tracks": [int(track) for track in ids],
                        "common_frames": frames,
                    }
                    if frames < settings.min_common_frames:
                        affinities.append({**record, "fraction": None})
                        continue
                    distance = epipolar_distance_px(
                        cameras[a], cameras[b], pixels[a][i][both], pixels[b][j][both]
                    )
                    fraction = float(np.median(distance) / heights[a][i])
                    affinities.append({**record, "fraction": round(fraction, 5)})
                    pairs.append((fraction, a, i, b, j))
    # Union-find over (view, track), closest pairs first.
    parent = {(v, k): (v, k) for v, view in enumerate(views) for k in range(view.people.people)}

    def root(node):
        while parent[node] != node:
            parent[node] = parent[parent[node]]
            node = parent[node]
        return node

    def members(node) -> list[tuple[int, int]]:
        top = root(node)
        return [other for other in parent if root(other) == top]

    for fraction, a, i, b, j in sorted(pairs):
        if fraction > settings.max_epipolar_fraction:
            break
        left, right = root((a, i)), root((b, j))
        if left == right:
            continue
        joined = members((a, i)) + members((b, j))
        clash = any(
            v == w and k != m and _overlap(views[v], k, m) for v, k in joined for w, m in joined
        )
        if not clash:
            parent[right] = left
    groups: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for node in parent:
        groups.setdefault(root(node), []).append(node)
    people = []
    for group in groups.values():
        tracks = tuple(
            tuple(sorted(k for v, k in group if v == view)) for view in range(len(views))
        )
        person = Person(tracks)
        if person.views() >= settings.min_views:
            people.append(person)

    def seen_frames(person: Person) -> int:
        return sum(
            int((views[v].people.source_pass[k] != 0).sum())
            for v, members_ in enumerate(person.tracks)
            for k in members_
        )

    people.sort(key=lambda p: (-seen_frames(p), p.tracks))
    return people, affinities


def person_pixels(views: Sequence[View], person: Person) -> tuple[np.ndarray, np.ndarray]:
    """(V, T, 33, 2) pixels and (V, T, 33) visibility of ``person`` in every view (NaN and
    0 where the view did not see them)."""
    frames = views[0].people.timestamps_s.shape[0]
    pixels = np.full((len(views), frames, BLAZEPOSE_LANDMARKS, 2), np.nan)
    visibility = np.zeros((len(views), frames, BLAZEPOSE_LANDMARKS))
    for v, tracks in enumerate(person.tracks):
        all_pixels = views[v].pixels()
        for k in tracks:
            found = views[v].people.source_pass[k] != 0
            pixels[v, found] = all_pixels[k, found]
            visibility[v, found] = np.nan_to_num(views[v].people.visibility[k, found])
    return pixels, visibility


def _body_observations(
    views: Sequence[View], people: Sequence[Person], min_visibility: float
) -> tuple[np.ndarray, np.ndarray]:
    """Every person's body landmarks in every view, side by side: (V, N, 2) pixels and
    (V, N) weights (0 below ``min_visibility``), to check a reading with."""
    observed = [person_pixels(views, person) for person in people]
    pixels = np.concatenate(
        [p[:, :, BODY_LANDMARKS].reshape(len(views), -1, 2) for p, _ in observed], axis=1
    )
    weight = np.concatenate(
        [w[:, :, BODY_LANDMARKS].reshape(len(views), -1) for _, w in observed], axis=1
    )
    return pixels, np.where(weight >= min_visibility, weight, 0.0)


def reconstruct(
    views: Sequence[View],
    readings: Sequence[CameraCalibration],
    settings: MultiviewSettings | None = None,
) -> Multiview:
    """Every person seen in at least two of ``views`` (module doc). Association needs the
    cameras' geometry and the reading of the calibration needs associated points, so each
    reading associates the people itself and is checked on them; the one that fits best is
    kept. InputError naming the file at fault for views that do not line up, a calibration
    that does not fit, or nobody seen in two views."""
    settings = settings or MultiviewSettings()
    names = [view.camera for view in views]
    readings = [reading.subset(names) for reading in readings]
    fps = check_views(views, readings[0])
    if settings.selection == "in_time" and len(views) > MAX_SUBSET_VIEWS:
        raise InputError(
            readings[0].source,
            f"{len(views)} views: choosing views over the clip takes at most "
            f"{MAX_SUBSET_VIEWS} (every subset is a candidate); set "
            "video.multiview_settings.selection: per_frame",
        )
    associations, checks = [], []
    for reading in readings:
        people, affinities = associate(views, reading, settings)
        associations.append((people, affinities))
        if people:
            pixels, weights = _body_observations(views, people, settings.min_visibility)
            checks.append(check_reading(reading, pixels, weights))
        else:
            checks.append(ReadingCheck(reading.interpretation, np.inf, 0.0, 0))
    if not any(people for people, _ in associations):
        raise InputError(
            readings[0].source,
            f"no person is seen in {settings.min_views} of the views {names} under any "
            f"reading of the calibration (epipolar affinity within "
            f"{settings.max_epipolar_fraction:g} of a box height)",
        )
    index = best_reading(readings, checks, settings.max_median_reprojection_px)
    calibration = readings[index]
    people, affinities = associations[index]
    reconstructions = [
        _triangulated(views, calibration, person, settings, fps) for person in people
    ]
    return Multiview(
        calibration=calibration,
        reading_checks=tuple(checks),
        people=tuple(reconstructions),
        timestamps_s=views[0].people.timestamps_s.astype(np.float64),
        fps=fps,
        affinities=tuple(affinities),
    )


def mirror_sides(
    calibration: CameraCalibration,
    pixels: np.ndarray,
    visibility: np.ndarray,
    settings: MultiviewSettings,
) -> np.ndarray:
    """(V, T) True where a view's detection has the person's sides the wrong way round.
    Per frame every combination of views mirrored (left and right exchanged) is tried on
    the body landmarks, and the one whose triangulation reprojects best (median error) is
    kept; of two that fit equally, the one that mirrors fewer views (mirroring every view
    fits exactly as well and only exchanges the labels). Beyond
    ``MAX_MIRROR_SEARCH_VIEWS`` views, one view mirrored at a time."""
    views, frames = pixels.shape[:2]
    body = list(BODY_LANDMARKS)
    mirrored_body = [MIRRORED[j] for j in body]
    if views <= MAX_MIRROR_SEARCH_VIEWS:
        combinations = np.array(
            [[(code >> v) & 1 for v in range(views)] for code in range(2**views)], dtype=bool
        )
    else:  # 2^V combinations would be too many: one view mirrored at a time
        combinations = np.vstack([np.zeros((1, views), dtype=bool), np.eye(views, dtype=bool)])
    combinations = combinations[np.argsort(combinations.sum(axis=1), kind="stable")]
    seen = np.isfinite(pixels[:, :, body]).all(axis=-1).any(axis=-1)  # (V, T)
    flips = np.zeros((views, frames), dtype=bool)
    for frame in np.flatnonzero(seen.sum(axis=0) >= settings.min_views):
        trial_pixels = np.stack(
            [
                np.where(
                    combo[:, None, None], pixels[:, frame, mirrored_body], pixels[:, frame, body]
                )
                for combo in combinations
            ],
            axis=1,
        ).reshape(views, -1, 2)
        trial_weights = np.stack(
            [
                np.where(
                    combo[:, None], visibility[:, frame, mirrored_body], visibility[:, frame, body]
                )
                for combo in combinations
            ],
            axis=1,
        ).reshape(views, -1)
        result = triangulate(calibration, trial_pixels, trial_weights)
        errors = result.errors_px.reshape(views, len(combinations), len(body))
        with np.errstate(invalid="ignore"):
            scores = np.array(
                [
                    np.median(e[np.isfinite(e)]) if np.isfinite(e).any() else np.inf
                    for e in errors.transpose(1, 0, 2)
                ]
            )
        best = int(np.argmin(scores))  # the first of equals mirrors the fewest views
        flips[:, frame] = combinations[best] & seen[:, frame]
    return flips


def _triangulated(
    views: Sequence[View],
    calibration: CameraCalibration,
    person: Person,
    settings: MultiviewSettings,
    fps: float,
) -> Reconstruction:
    pixels, visibility = person_pixels(views, person)
    flips = mirror_sides(calibration, pixels, visibility, settings)
    pixels[flips] = pixels[flips][:, list(MIRRORED)]
    visibility[flips] = visibility[flips][:, list(MIRRORED)]
    frames = pixels.shape[1]
    if settings.selection == "in_time":
        result = triangulate_track(
            calibration,
            pixels,
            visibility,
            settings.max_reprojection_px,
            settings.min_views,
            TrackSettings(
                step_scale_m=settings.step_speed_m_s / fps,
                view_cost=settings.view_cost,
                gap_cost=settings.gap_cost,
                jump_cost=settings.jump_cost,
            ),
        )
    else:
        result = triangulate(
            calibration,
            pixels.reshape(len(views), -1, 2),
            visibility.reshape(len(views), -1),
            max_error_px=settings.max_reprojection_px,
            min_views=settings.min_views,
        )
    used = result.used.reshape(len(views), frames, BLAZEPOSE_LANDMARKS)
    errors = result.errors_px.reshape(len(views), frames, BLAZEPOSE_LANDMARKS)
    count = used.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_visibility = np.where(used, visibility, 0.0).sum(axis=0) / count
        rms = np.sqrt(np.square(np.where(used, errors, 0.0)).sum(axis=0) / count)
    fit = np.clip(1.0 - rms / settings.max_reprojection_px, 0.0, 1.0)
    confidence = np.nan_to_num(mean_visibility * (count / len(views)) * fit)
    return Reconstruction(
        points=result.points.reshape(frames, BLAZEPOSE_LANDMARKS, 3),
        used=used,
        errors_px=errors,
        confidence=np.where(count >= settings.min_views, confidence, 0.0),
        tracks=tuple(
            tuple(int(views[v].people.track_ids[k]) for k in tracks)
            for v, tracks in enumerate(person.tracks)
        ),
    )
