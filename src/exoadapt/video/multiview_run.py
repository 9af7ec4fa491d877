"""Rule multiview_to_smpl's work: every view's people, the calibration, one person's clip
and a report of how well the views agreed (results/video/multiview/{clip}/reconstruction.json)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from exoadapt.errors import InputError
from exoadapt.io import atomic_write_json
from exoadapt.motion.clip import ClipMeta, MotionClip, portable_path, sha256_of, write_clip
from exoadapt.video.calibration import read_calibration
from exoadapt.video.landmarks import read_people
from exoadapt.video.multiview import Multiview, MultiviewSettings, View, reconstruct
from exoadapt.video.multiview_clip import TemporalSettings, multiview_to_clip
from exoadapt.video.to_smpl import VideoSettings

HIPS = (23, 24)


@dataclass(frozen=True)
class MultiviewFiles:
    people: tuple[Path, ...]  # rule multiview_people's files, one per camera
    cameras: tuple[str, ...]
    calibration: Path
    videos: tuple[Path, ...]  # the recordings, for the clip's provenance
    clip: Path  # out: the MotionClip
    report: Path  # out: JSON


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
    files: MultiviewFiles,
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
    views = [
        View(str(path), camera, read_people(path))
        for path, camera in zip(files.people, files.cameras, strict=True)
    ]
    reconstruction = reconstruct(aligned_views(views, offsets), readings, settings)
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
    report = {
        "calibration": portable_path(files.calibration),
        "reading": reconstruction.calibration.interpretation,
        "reading_checks": [asdict(check) for check in reconstruction.reading_checks],
        "people": summary,
        "kept_person": index,
        "bone_length_cv": clip.meta.extra["bone_length_cv"],
        "affinities": list(reconstruction.affinities),
    }
    write_clip(clip, files.clip)
    atomic_write_json(files.report, _finite(report))
    return clip


def _finite(value: Any) -> Any:
    """JSON without NaN or infinity (a reading that triangulated nothing)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    return value
