"""Rule multiview_to_smpl's work: every view's people, the calibration, one person's clip
and a report of how well the views agreed (results/video/multiview/{clip}/reconstruction.json):
the calibration's reading and every reading's check, each person's reprojection error, the
followed person's bone-length variation, for each camera left out how far that person's
elbow flexion from the other views lies from the one from all of them, and for each view
how far the monocular flexion (that view's BlazePose world landmarks) lies from it and
whether that error grows where the arm points along the camera's axis."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from exoadapt.errors import InputError
from exoadapt.io import atomic_write_json, without_non_finite
from exoadapt.motion.clip import ClipMeta, MotionClip, portable_path, sha256_of, write_clip
from exoadapt.video.calibration import read_calibration
from exoadapt.video.landmarks import read_people
from exoadapt.video.multiview import Multiview, MultiviewSettings, View, reconstruct
from exoadapt.video.multiview_clip import TemporalSettings, clean_in_time, multiview_to_clip
from exoadapt.video.to_smpl import VideoSettings

HIPS = (23, 24)


@dataclass(frozen=True)
class MultiviewInputs:
    people: tuple[Path, ...]  # rule multiview_people's files, one per camera
    cameras: tuple[str, ...]
    calibration: Path
    videos: tuple[Path, ...]  # the recordings (provenance, the quick look's frames)

    def views(self, offsets: Sequence[int] | None) -> list[View]:
        views = [
            View(str(path), camera, read_people(path))
            for path, camera in zip(self.people, self.cameras, strict=True)
        ]
        return aligned_views(views, offsets)


def aligned_views(views: Sequence[View], offsets: Sequence[int] | None) -> list[View]:
    """The views with ``offsets`` frames skipped at each one's start and all cut to the
    shortest; without offsets, as given (``check_views`` refuses unequal lengths)."""
    if offsets is None:
        return list(views)
    if len(offsets) != len(views):
        raise ValueError(f"{len(offsets)} offsets for {len(views)} views")
    lengths = [
        view.people.timestamps_s.shape[0] - offset
        for view, offset in zip(views, offsets, strict=True)
    ]
    if min(lengths) < 2:
        raise InputError(views[0].source, f"offsets {list(offsets)} leave fewer than 2 frames")
    frames = min(lengths)
    out = []
    for view, offset in zip(views, offsets, strict=True):
        people = view.people
        cut = slice(offset, offset + frames)
        out.append(
            replace(
                view,
                people=replace(
                    people,
                    timestamps_s=people.timestamps_s[cut] - people.timestamps_s[offset],
                    world=people.world[:, cut],
                    image=people.image[:, cut],
                    visibility=people.visibility[:, cut],
                    box=people.box[:, cut],
                    source_pass=people.source_pass[:, cut],
                ),
            )
        )
    return out


def choose_person(
    reconstruction: Multiview, rule: str, point: Sequence[float] = (0.0, 0.0, 0.0)
) -> int:
    """The index of the person to keep: ``most_seen`` the first (people are ordered by the
    frames they were seen in), ``central`` the one whose median hip midpoint lies nearest
    ``point`` (the calibration's world, metres)."""
    if rule == "most_seen":
        return 0
    if rule == "central":
        distances = []
        for person in reconstruction.people:
            hips = np.nanmedian(person.points[:, list(HIPS)].mean(axis=1), axis=0)
            offset = hips - np.asarray(point, dtype=float)
            distances.append(float(np.linalg.norm(offset)) if np.isfinite(hips).all() else np.inf)
        return int(np.argmin(distances))
    raise ValueError(f"unknown rule {rule!r}")


ARMS = {"left": (11, 13, 15), "right": (12, 14, 16)}  # shoulder, elbow, wrist landmarks


def elbow_flexion_deg(points: np.ndarray) -> dict[str, np.ndarray]:
    """Per arm the elbow flexion (T,) in degrees, 0 with the arm straight, from landmarks
    (T, 33, 3): the angle between the upper arm and the forearm, turned round."""
    flexion = {}
    for arm, (shoulder, elbow, wrist) in ARMS.items():
        upper = points[:, shoulder] - points[:, elbow]
        fore = points[:, wrist] - points[:, elbow]
        with np.errstate(invalid="ignore"):
            cosine = np.sum(upper * fore, axis=1) / (
                np.linalg.norm(upper, axis=1) * np.linalg.norm(fore, axis=1)
            )
        flexion[arm] = 180.0 - np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    return flexion


def triangulated_flexion(
    points: np.ndarray, fps: float, temporal: TemporalSettings, video_settings: VideoSettings
) -> dict[str, np.ndarray]:
    """``elbow_flexion_deg`` of triangulated landmarks as the clip takes them, cleaned in
    time (``multiview_clip.clean_in_time``)."""
    cleaned, _, _ = clean_in_time(points, np.ones(points.shape[:2]), fps, temporal, video_settings)
    return elbow_flexion_deg(cleaned)


def _against(flexion: dict[str, np.ndarray], reference: dict[str, np.ndarray]) -> dict:
    """Per arm the RMS difference (deg) of ``flexion`` from ``reference`` over the frames
    both have (None without any), and that number of frames."""
    record: dict[str, Any] = {}
    for arm in ARMS:
        both = np.isfinite(flexion[arm]) & np.isfinite(reference[arm])
        rms = np.sqrt(np.mean((flexion[arm][both] - reference[arm][both]) ** 2))
        record[f"{arm}_elbow_rms_deg"] = round(float(rms), 2) if both.any() else None
        record[f"{arm}_frames"] = int(both.sum())
    return record


def leave_one_camera_out(
    views: Sequence[View],
    readings: Sequence[Any],
    reference: dict[str, np.ndarray],
    follow: str,
    follow_point: Sequence[float],
    settings: MultiviewSettings,
    temporal: TemporalSettings,
    video_settings: VideoSettings,
    fps: float,
) -> list[dict[str, Any]]:
    """For each camera left out, the followed person's elbow flexion from the others
    against ``reference`` (``triangulated_flexion`` from every view): RMS difference per
    arm (deg) over the frames both have, or why the rest could not be reconstructed."""
    out = []
    for left_out in range(len(views)):
        rest = [view for index, view in enumerate(views) if index != left_out]
        record: dict[str, Any] = {"without": views[left_out].camera}
        if len(rest) < settings.min_views:
            out.append({**record, "error": f"fewer than {settings.min_views} views left"})
            continue
        try:
            subset = reconstruct(rest, readings, settings)
        except InputError as error:
            out.append({**record, "error": str(error)})
            continue
        person = subset.people[choose_person(subset, follow, follow_point)]
        flexion = triangulated_flexion(person.points, fps, temporal, video_settings)
        out.append({**record, **_against(flexion, reference)})
    return out


def monocular_against_views(
    views: Sequence[View], tracks: Sequence[Sequence[int]], reference: dict[str, np.ndarray]
) -> list[dict[str, Any]]:
    """For each view, the followed person's elbow flexion from that view alone (BlazePose's
    world landmarks of their track, the monocular path's input) against ``reference``
    (``triangulated_flexion`` from every view): RMS difference per arm (deg). ``tracks``:
    per view the person's track ids."""
    return [
        {
            "camera": view.camera,
            **_against(elbow_flexion_deg(monocular_world(view, ids)), reference),
        }
        for view, ids in zip(views, tracks, strict=True)
    ]


def depth_share(world: np.ndarray) -> dict[str, np.ndarray]:
    """Per arm (T,) how far its upper arm or forearm points along the camera's axis, the
    larger of the two: |z| over the length of the segment in BlazePose's world landmarks
    (T, 33, 3), whose z is depth. Near 1 the segment points at or away from the camera,
    where a single view has the least to go on."""
    share = {}
    for arm, (shoulder, elbow, wrist) in ARMS.items():
        segments = (world[:, elbow] - world[:, shoulder], world[:, wrist] - world[:, elbow])
        with np.errstate(invalid="ignore", divide="ignore"):
            ratios = [np.abs(s[:, 2]) / np.linalg.norm(s, axis=1) for s in segments]
        share[arm] = np.maximum(*ratios)
    return share


def depth_share_against_error(
    views: Sequence[View], tracks: Sequence[Sequence[int]], reference: dict[str, np.ndarray]
) -> list[dict[str, Any]]:
    """For each view and arm, whether the monocular flexion's error against ``reference``
    grows as the arm points along the camera's axis (``depth_share``): the Spearman rank
    correlation of the two over the frames both have (None under 10 frames)."""
    from scipy.stats import spearmanr

    out = []
    for view, ids in zip(views, tracks, strict=True):
        world = monocular_world(view, ids)
        flexion, share = elbow_flexion_deg(world), depth_share(world)
        record: dict[str, Any] = {"camera": view.camera}
        for arm in ARMS:
            error = np.abs(flexion[arm] - reference[arm])
            both = np.isfinite(error) & np.isfinite(share[arm])
            rho = spearmanr(share[arm][both], error[both]).statistic if both.sum() >= 10 else None
            record[f"{arm}_spearman"] = None if rho is None else round(float(rho), 3)
            record[f"{arm}_frames"] = int(both.sum())
        out.append(record)
    return out


def monocular_world(view: View, track_ids: Sequence[int]) -> np.ndarray:
    """(T, 33, 3) BlazePose world landmarks of a person's tracks in one view (the monocular
    path's input), NaN in the frames none of them was found."""
    world = np.full(view.people.world.shape[1:], np.nan)
    for track in track_ids:
        k = int(np.flatnonzero(view.people.track_ids == track)[0])
        found = view.people.source_pass[k] != 0
        world[found] = view.people.world[k, found]
    return world


# Two views always agree on a point up to the epipolar error, so only a third view checks
# it: a frame's flexion counts as checked where each of the arm's three landmarks was
# triangulated from at least this many views.
CHECKED_VIEWS = 3


def checked_flexion(
    flexion: dict[str, np.ndarray], used: np.ndarray, min_views: int = CHECKED_VIEWS
) -> dict[str, np.ndarray]:
    """``flexion`` (per arm, (T,)) where the arm's shoulder, elbow and wrist were each
    triangulated from ``min_views`` views or more (``used``: (V, T, 33)), NaN elsewhere."""
    views = used.sum(axis=0)
    return {
        arm: np.where((views[:, list(landmarks)] >= min_views).all(axis=1), flexion[arm], np.nan)
        for arm, landmarks in ARMS.items()
    }


def reprojection_summary(reconstruction: Multiview) -> list[dict[str, Any]]:
    out = []
    for index, person in enumerate(reconstruction.people):
        errors = person.used_errors()
        out.append(
            {
                "person": index,
                "tracks": [list(t) for t in person.tracks],
                "reprojection_px_median": round(float(np.median(errors)), 3),
                "reprojection_px_p95": round(float(np.percentile(errors, 95)), 3),
                "views_used_median": float(np.median(person.views_used)),
            }
        )
    return out


def run_multiview(
    files: MultiviewInputs,
    clip_out: Path,
    report_out: Path,
    *,
    performer: str,
    task: str | None,
    follow: str,
    follow_point: Sequence[float],
    offsets: Sequence[int] | None,
    settings: MultiviewSettings,
    temporal: TemporalSettings,
    video_settings: VideoSettings,
) -> MotionClip:
    readings = read_calibration(files.calibration)
    views = files.views(offsets)
    reconstruction = reconstruct(views, readings, settings)
    index = choose_person(reconstruction, follow, follow_point)
    summary = reprojection_summary(reconstruction)
    meta = ClipMeta(
        source_format="multiview",
        performer=performer,
        task=task,
        source_file=portable_path(files.calibration),
        source_sha256=sha256_of(files.calibration),
        extra={
            "calibration_reading": reconstruction.calibration.interpretation,
            "cameras": list(files.cameras),
            "videos": [{"path": portable_path(v), "sha256": sha256_of(v)} for v in files.videos],
            "person": index,
            "people": len(reconstruction.people),
            "follow": {"rule": follow, "point": list(follow_point)},
            "offsets_frames": list(offsets) if offsets is not None else None,
            "reprojection": summary[index],
            "multiview_settings": asdict(settings),
        },
    )
    clip = multiview_to_clip(
        reconstruction.people[index],
        reconstruction.fps,
        video_settings,
        temporal,
        source=files.calibration,
        meta=meta,
    )
    followed = reconstruction.people[index]
    fps = reconstruction.fps
    reference = triangulated_flexion(followed.points, fps, temporal, video_settings)
    cameras_out = leave_one_camera_out(
        views, readings, reference, follow, follow_point, settings, temporal, video_settings, fps
    )
    monocular = monocular_against_views(views, followed.tracks, reference)
    checked_reference = checked_flexion(reference, followed.used)
    monocular_checked = monocular_against_views(views, followed.tracks, checked_reference)
    report = {
        "calibration": portable_path(files.calibration),
        "reading": reconstruction.calibration.interpretation,
        "reading_checks": [asdict(check) for check in reconstruction.reading_checks],
        "people": summary,
        "kept_person": index,
        "bone_length_cv": clip.meta.extra["bone_length_cv"],
        "leave_one_camera_out": cameras_out,
        "monocular_against_views": monocular,
        # The same over the frames a third view checks (CHECKED_VIEWS): the monocular
        # error without the two-view frames' own.
        "monocular_against_checked_views": monocular_checked,
        # Does a depth-ambiguity flag (the arm along the camera's axis) predict the
        # monocular error, over the checked frames? Rank correlation per view and arm.
        "depth_share_against_error": depth_share_against_error(
            views, followed.tracks, checked_reference
        ),
        "affinities": list(reconstruction.affinities),
    }
    write_clip(clip, clip_out)
    atomic_write_json(report_out, without_non_finite(report))
    return clip


def run_quicklook(
    files: MultiviewInputs,
    *,
    follow: str,
    follow_point: Sequence[float],
    offsets: Sequence[int] | None,
    settings: MultiviewSettings,
    sheet: Path,
    elbow: Path,
    sheet_frames: int = 4,
) -> None:
    """Rule multiview_quicklook: the contact sheet and the elbow plot of the person
    followed (``exoadapt.video.multiview_quicklook``), reconstructed as rule
    multiview_to_smpl does (before the temporal filters)."""
    from exoadapt.video.multiview_quicklook import contact_sheet, elbow_plot

    views = files.views(offsets)
    reconstruction = reconstruct(views, read_calibration(files.calibration), settings)
    person = reconstruction.people[choose_person(reconstruction, follow, follow_point)]
    count = person.points.shape[0]
    frames = sorted({round(f) for f in np.linspace(0, count - 1, sheet_frames + 2)[1:-1]})
    contact_sheet(
        files.videos, views, reconstruction.calibration, person, frames, sheet, offsets=offsets
    )
    elbow_plot(views, person, reconstruction.fps, elbow)
