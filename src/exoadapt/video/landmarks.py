"""The pose estimator's output for one video: results/video/{clip}/landmarks.npz (the
person followed, ``VideoLandmarks``) or, with ``estimate --people``, every person it
tracked (``PeopleLandmarks``: the same arrays with a leading person axis, and track_ids).

Written by the estimator in the pose environment, read by the main environment; numpy,
exoadapt.io and the standard library only. One row per decoded video frame; the landmarks
are those of the person followed (see exoadapt.video.tracks), NaN in frames where that
person was not found.

Arrays:
  timestamps_s (T,)        presentation time of each frame, from the container
  world        (T, 33, 3)  BlazePose world landmarks, metres, origin between the hips,
                           MediaPipe axes: x to the image's right, y down, z away from camera
  image        (T, 33, 3)  normalised full-frame image coordinates: x, y are 0..1 inside the
                           frame (limbs outside it go beyond); z on the scale of x
  visibility   (T, 33)     BlazePose visibility in [0, 1]
  box          (T, 4)      x0, y0, x1, y1 of the followed person, normalised full-frame
  source_pass  (T,)        0 not found, 1 full-frame tracking, 2 re-detected in a crop
  meta         JSON        video {path, sha256, fps, fps_container, width, height, codec,
                           frame_count, container_frame_count, timestamp_source},
                           estimator {name, model_complexity, mediapipe_version, ...},
                           track_rule, tracks [{id, first_frame, last_frame, frames_detected,
                           median_box, summed_area}], chosen_track_id, frames_found
world, image, visibility and box are NaN in frames where the person was not found.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from exoadapt.errors import InputError
from exoadapt.io import load_npz_arrays, write_npz

BLAZEPOSE_LANDMARKS = 33
FORMAT_VERSION = 1
NOT_FOUND, FULL_FRAME, CROP = 0, 1, 2


@dataclass(frozen=True)
class VideoLandmarks:
    timestamps_s: np.ndarray
    world: np.ndarray
    image: np.ndarray
    visibility: np.ndarray
    box: np.ndarray
    source_pass: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def frame_count(self) -> int:
        return int(self.timestamps_s.shape[0])

    @property
    def found(self) -> np.ndarray:
        return self.source_pass != NOT_FOUND


class LandmarksError(InputError):
    """A landmarks file that breaks the contract; the message names the file."""

    def __init__(self, message: str) -> None:
        source, _, problem = message.partition(": ")
        super().__init__(source, problem)


def check_landmarks(landmarks: VideoLandmarks, source: str | Path) -> None:
    frames = landmarks.frame_count
    shapes = {
        "world": (frames, BLAZEPOSE_LANDMARKS, 3),
        "image": (frames, BLAZEPOSE_LANDMARKS, 3),
        "visibility": (frames, BLAZEPOSE_LANDMARKS),
        "box": (frames, 4),
        "source_pass": (frames,),
    }
    for name, shape in shapes.items():
        actual = getattr(landmarks, name).shape
        if actual != shape:
            raise LandmarksError(f"{source}: {name} must be {shape}, got {actual}")
    if frames < 2:
        raise LandmarksError(f"{source}: a video needs at least 2 frames, got {frames}")
    if not np.all(np.diff(landmarks.timestamps_s) > 0):
        raise LandmarksError(f"{source}: timestamps_s must increase")
    if not np.isin(landmarks.source_pass, (NOT_FOUND, FULL_FRAME, CROP)).all():
        raise LandmarksError(f"{source}: source_pass must be 0, 1 or 2")
    found = landmarks.found
    for name in ("world", "image", "box"):
        if not np.isfinite(getattr(landmarks, name)[found]).all():
            raise LandmarksError(f"{source}: non-finite {name} in frames marked found")


def write_landmarks(landmarks: VideoLandmarks, path: str | Path) -> None:
    """Write atomically with reproducible bytes (fixed member timestamps, no pickles)."""
    check_landmarks(landmarks, path)
    meta = json.dumps({"format_version": FORMAT_VERSION, **landmarks.meta}, sort_keys=True)
    write_npz(
        path,
        {
            "timestamps_s": landmarks.timestamps_s.astype(np.float64),
            "world": landmarks.world.astype(np.float32),
            "image": landmarks.image.astype(np.float32),
            "visibility": landmarks.visibility.astype(np.float32),
            "box": landmarks.box.astype(np.float32),
            "source_pass": landmarks.source_pass.astype(np.int8),
            "meta": np.array(meta),
        },
    )


def read_landmarks(path: str | Path) -> VideoLandmarks:
    path = Path(path)
    names = ("timestamps_s", "world", "image", "visibility", "box", "source_pass", "meta")
    arrays, meta = _read_arrays(path, names)
    landmarks = VideoLandmarks(
        timestamps_s=arrays["timestamps_s"],
        world=arrays["world"],
        image=arrays["image"],
        visibility=arrays["visibility"],
        box=arrays["box"],
        source_pass=arrays["source_pass"],
        meta=meta,
    )
    check_landmarks(landmarks, path)
    return landmarks


# ------------------------------------------------------------------ every person of a video


@dataclass(frozen=True)
class PeopleLandmarks:
    """Every person the estimator tracked in one video (``estimate --people``): the arrays
    of ``VideoLandmarks`` with a leading person axis, one per track in ``track_ids``."""

    timestamps_s: np.ndarray  # (T,)
    track_ids: np.ndarray  # (P,)
    world: np.ndarray  # (P, T, 33, 3)
    image: np.ndarray  # (P, T, 33, 3)
    visibility: np.ndarray  # (P, T, 33)
    box: np.ndarray  # (P, T, 4)
    source_pass: np.ndarray  # (P, T)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def people(self) -> int:
        return int(self.track_ids.shape[0])

    def person(self, index: int) -> VideoLandmarks:
        return VideoLandmarks(
            timestamps_s=self.timestamps_s,
            world=self.world[index],
            image=self.image[index],
            visibility=self.visibility[index],
            box=self.box[index],
            source_pass=self.source_pass[index],
            meta={**self.meta, "chosen_track_id": int(self.track_ids[index])},
        )


PEOPLE_ARRAYS = ("timestamps_s", "track_ids", "world", "image", "visibility", "box",
                 "source_pass", "meta")  # fmt: skip


def check_people(people: PeopleLandmarks, source: str | Path) -> None:
    if people.track_ids.ndim != 1 or people.people < 1:
        raise LandmarksError(f"{source}: track_ids must list at least one person")
    if len(set(people.track_ids.tolist())) != people.people:
        raise LandmarksError(f"{source}: a track id is listed twice")
    for name in ("world", "image", "visibility", "box", "source_pass"):
        if getattr(people, name).shape[0] != people.people:
            raise LandmarksError(f"{source}: {name} must have one entry per person")
    for index in range(people.people):
        check_landmarks(people.person(index), f"{source} (track {people.track_ids[index]})")


def _read_arrays(path: Path, names: tuple[str, ...]) -> tuple[dict[str, np.ndarray], dict]:
    arrays = load_npz_arrays(path)  # an InputError naming the file if unreadable
    missing = [name for name in names if name not in arrays]
    if missing:
        raise LandmarksError(f"{path}: missing arrays {missing}")
    try:
        meta = json.loads(str(arrays["meta"]))
    except json.JSONDecodeError as error:
        raise LandmarksError(f"{path}: meta is not JSON ({error})") from None
    if not isinstance(meta, dict):
        raise LandmarksError(f"{path}: meta must be a JSON object")
    if meta.pop("format_version", None) != FORMAT_VERSION:
        raise LandmarksError(f"{path}: unsupported format version")
    return arrays, meta


def write_people(people: PeopleLandmarks, path: str | Path) -> None:
    """Write atomically with reproducible bytes, as ``write_landmarks``."""
    check_people(people, path)
    meta = json.dumps({"format_version": FORMAT_VERSION, **people.meta}, sort_keys=True)
    write_npz(
        path,
        {
            "timestamps_s": people.timestamps_s.astype(np.float64),
            "track_ids": people.track_ids.astype(np.int32),
            "world": people.world.astype(np.float32),
            "image": people.image.astype(np.float32),
            "visibility": people.visibility.astype(np.float32),
            "box": people.box.astype(np.float32),
            "source_pass": people.source_pass.astype(np.int8),
            "meta": np.array(meta),
        },
    )


def read_people(path: str | Path) -> PeopleLandmarks:
    path = Path(path)
    arrays, meta = _read_arrays(path, PEOPLE_ARRAYS)
    people = PeopleLandmarks(
        **{name: arrays[name] for name in PEOPLE_ARRAYS if name != "meta"}, meta=meta
    )
    check_people(people, path)
    return people
