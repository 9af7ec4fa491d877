"""Videos named in the config (video.clips) and the estimator's command-line arguments."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from exoadapt.errors import InputError
from exoadapt.paths import input_path
from exoadapt.video.to_smpl import VideoSettings
from exoadapt.video.tracks import TrackRule

VIDEO_SOURCE = "video"  # the results/motion/{source} folder of video clips
MULTIVIEW_SOURCE = "multiview"  # ... and of clips triangulated from calibrated views
MULTIVIEW_RULES = ("most_seen", "central")


@dataclass(frozen=True)
class VideoClipSource:
    clip: str
    path: Path
    performer: str
    task: str | None = None
    follow: dict[str, Any] = field(default_factory=dict)  # rule, region, time_window_s

    @property
    def output(self) -> str:
        return f"results/motion/{VIDEO_SOURCE}/{self.clip}.npz"

    def estimator_arguments(self) -> list[str]:
        """Arguments of ``python -m exoadapt.video.estimate`` for the person to follow."""
        arguments = ["--rule", str(self.follow.get("rule", "largest"))]
        if self.follow.get("region") is not None:
            arguments += ["--region", *map(str, self.follow["region"])]
        if self.follow.get("time_window_s") is not None:
            arguments += ["--time-window", *map(str, self.follow["time_window_s"])]
        return arguments


def video_sources(
    entries: Sequence[Mapping[str, Any]], repo_root: Path, task_ids: Sequence[str], source: str
) -> tuple[VideoClipSource, ...]:
    parsed, seen = [], set()
    for index, entry in enumerate(entries):
        key = f"video.clips[{index}]"
        if entry["clip"] in seen:
            raise InputError(source, f"clip {entry['clip']!r} listed twice", key)
        seen.add(entry["clip"])
        if entry.get("task") is not None and entry["task"] not in task_ids:
            raise InputError(source, f"unknown task {entry['task']!r}", f"{key}.task")
        follow = dict(entry.get("follow", {}))
        try:  # the same checks the estimator makes, but now, naming the config key
            TrackRule(**follow)
        except (TypeError, ValueError) as error:
            raise InputError(source, str(error), f"{key}.follow") from None
        path = input_path(entry["path"], repo_root)
        parsed.append(
            VideoClipSource(
                clip=entry["clip"],
                path=path,
                performer=entry["performer"],
                task=entry.get("task"),
                follow=follow,
            )
        )
    return tuple(parsed)


def video_settings(block: Mapping[str, Any]) -> VideoSettings:
    return VideoSettings(
        max_gap_s=float(block["max_gap_s"]),
        smoothing=str(block["smoothing"]),
        window_s=float(block["window_s"]),
        polyorder=int(block["polyorder"]),
        min_found_fraction=float(block["min_found_fraction"]),
    )


@dataclass(frozen=True)
class MultiviewClipSource:
    """One recording of synchronised calibrated views (config video.multiview), to one
    person's clip: the person chosen by ``follow`` among those reconstructed (rule
    ``most_seen``: seen in the most frames of every view together; ``central``: whose median
    hip midpoint lies nearest ``follow_point``, in the calibration's world in metres, e.g.
    the middle of a force platform)."""

    clip: str
    videos: tuple[Path, ...]
    calibration: Path
    cameras: tuple[str, ...]
    performer: str
    task: str | None = None
    follow: str = "most_seen"
    follow_point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offsets_frames: tuple[int, ...] | None = None  # frames to skip at each view's start

    @property
    def output(self) -> str:
        return f"results/motion/{MULTIVIEW_SOURCE}/{self.clip}.npz"

    def people_file(self, camera: str) -> str:
        return f"results/video/{MULTIVIEW_SOURCE}/{self.clip}/{camera}.people.npz"

    def video(self, camera: str) -> Path:
        return self.videos[self.cameras.index(camera)]


def multiview_sources(
    entries: Sequence[Mapping[str, Any]],
    repo_root: Path,
    task_ids: Sequence[str],
    source: str,
    taken: Sequence[str] = (),
) -> tuple[MultiviewClipSource, ...]:
    """The entries of config video.multiview, checked (``taken``: clip names already used by
    the monocular videos)."""
    parsed, seen = [], set(taken)
    for index, entry in enumerate(entries):
        key = f"video.multiview[{index}]"
        if entry["clip"] in seen:
            raise InputError(source, f"clip {entry['clip']!r} listed twice", key)
        seen.add(entry["clip"])
        videos, cameras = list(entry["videos"]), list(entry["cameras"])
        if len(videos) < 2:
            raise InputError(source, f"needs at least 2 videos, got {len(videos)}", key)
        if len(cameras) != len(videos):
            raise InputError(
                source, f"{len(videos)} videos but {len(cameras)} cameras", f"{key}.cameras"
            )
        if len(set(cameras)) != len(cameras):
            raise InputError(source, f"a camera named twice in {cameras}", f"{key}.cameras")
        if entry.get("task") is not None and entry["task"] not in task_ids:
            raise InputError(source, f"unknown task {entry['task']!r}", f"{key}.task")
        follow_block = entry.get("follow") or {}
        follow = str(follow_block.get("rule", "most_seen"))
        if follow not in MULTIVIEW_RULES:
            raise InputError(
                source, f"rule {follow!r}, not one of {list(MULTIVIEW_RULES)}", f"{key}.follow"
            )
        given = [float(v) for v in follow_block.get("point", (0.0, 0.0, 0.0))]
        if len(given) != 3:
            raise InputError(source, f"point needs x, y, z, got {given}", f"{key}.follow.point")
        point = (given[0], given[1], given[2])
        offsets = entry.get("offsets_frames")
        if offsets is not None and (
            len(offsets) != len(videos) or any(int(o) < 0 for o in offsets)
        ):
            raise InputError(
                source,
                f"needs one frame count of at least 0 per video, got {offsets}",
                f"{key}.offsets_frames",
            )
        parsed.append(
            MultiviewClipSource(
                clip=entry["clip"],
                videos=tuple(input_path(video, repo_root) for video in videos),
                calibration=input_path(entry["calibration"], repo_root),
                cameras=tuple(cameras),
                performer=entry["performer"],
                task=entry.get("task"),
                follow=follow,
                follow_point=point,
                offsets_frames=tuple(int(o) for o in offsets) if offsets is not None else None,
            )
        )
    return tuple(parsed)
