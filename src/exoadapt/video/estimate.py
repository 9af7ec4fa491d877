"""BlazePose landmarks of the person to follow in a video (runs in .venv-pose only).

    python -m exoadapt.video.estimate VIDEO OUT.npz [--rule largest|central|longest]
        [--region X0 Y0 X1 Y1] [--time-window T0 T1] [--max-gap-frames N]

Needs OpenCV and mediapipe's legacy solutions (their bundled models only: Pose with
model_complexity=1 and the full-range FaceDetection; nothing is downloaded).

How people are found. The legacy Pose follows a single person, so the estimator makes its own
candidates and links them into tracks (exoadapt.video.tracks):

  pass 1, every frame
    1. full frame: one Pose in tracking mode (static_image_mode=False) on the whole frame
       finds whoever it locks on to (source_pass 1); in the frame where its detector has
       just found somebody, a static Pose on a crop around them replaces its coarse first
       result (source_pass 2);
    2. discovery, every ``discover_every`` frames and in every frame with no live track:
       FaceDetection (full range) on the whole frame and on a grid of overlapping square
       tiles (faces far from the camera are too small at the detector's 192 px input
       otherwise); each face not inside a box already found proposes a body box below it;
    3. crops: a Pose in static mode on a square crop around (a) the box each live track
       predicts and no detection of this frame covers yet, largest track first, then (b) the
       face proposals, at most ``max_crops`` a frame; people already found in the frame are
       greyed out in the crop so that the detector finds somebody else (source_pass 2).
    The frame's detections (duplicates suppressed) are linked into tracks online.
  choice: the track to follow by the TrackRule (tracks.choose_track).
  pass 2: in frames where the followed track has no detection, from ``max_gap_frames``
    before its first to ``max_gap_frames`` after its last, a static Pose on a crop around
    its interpolated box (tracks.predict_boxes); a result is kept if its centre is within one
    box height of that box and it is not another track's detection (source_pass 2).

Pose calls: one a frame on the full frame, at most ``max_crops`` (default 2) crops, one more
where the full-frame Pose has just found somebody, and pass 2's few. Landmarks are not
smoothed here (smooth_landmarks=False) because full-frame and crop results are mixed;
smoothing comes later (exoadapt.video.to_smpl).

Bad input ends with exit status 2, one line on stderr naming the file, and no output file.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import logging
import math
import os
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exoadapt.video.landmarks import (
    BLAZEPOSE_LANDMARKS,
    CROP,
    FULL_FRAME,
    NOT_FOUND,
    PeopleLandmarks,
    VideoLandmarks,
    write_landmarks,
    write_people,
)
from exoadapt.video.tracks import (
    Detection,
    Track,
    Tracker,
    TrackRule,
    centre_distance,
    choose_track,
    iou,
    predict_boxes,
    suppress_duplicates,
)

LOG = logging.getLogger("exoadapt.video.estimate")
MODEL_COMPLEXITY = 1  # 0 and 2 are not bundled with mediapipe: they would be downloaded
PROGRESS_EVERY = 50
# Body box from a face box (face detector's box: brows to chin), in face-box sizes: a
# standing adult is about 12 of them tall; the width allows for arms held out.
BODY_HEIGHT_FACES, BODY_WIDTH_FACES, BODY_ABOVE_FACES = 12.0, 5.0, 1.0
CROP_SCALE = 1.5  # crop side / the larger side of the box (pixels)
MIN_CROP_PX = 160
TILE_FRACTION = 0.6  # face tile side / the frame's smaller side
GREY = 128


class VideoInputError(Exception):
    """Input the estimator refuses; the message names the file."""


@dataclass(frozen=True)
class EstimatorSettings:
    max_gap_frames: int = 15
    discover_every: int = 5
    max_crops: int = 2
    min_face_score: float = 0.5
    min_pose_detection: float = 0.5

    def to_dict(self) -> dict[str, Any]:
        return {
            "max_gap_frames": self.max_gap_frames,
            "discover_every": self.discover_every,
            "max_crops": self.max_crops,
            "min_face_score": self.min_face_score,
            "min_pose_detection_confidence": self.min_pose_detection,
            "crop_scale": CROP_SCALE,
            "min_crop_px": MIN_CROP_PX,
            "tile_fraction": TILE_FRACTION,
        }


# --------------------------------------------------------------------------- video input


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fourcc(value: float) -> str:
    code = int(value) & 0xFFFFFFFF
    text = "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4))
    return text.strip() if text.isprintable() else f"0x{code:08x}"


class Video:
    """Frames of a video file (BGR) with their container timestamps; refuses bad input.

    Opening reads the first two frames, so a file that is not a decodable video of at least
    two frames fails before any model is loaded.
    """

    def __init__(self, path: str | Path) -> None:
        import cv2

        self.given = str(path)
        self.path = Path(path)
        if not self.path.exists():
            raise VideoInputError(f"{self.given}: file not found")
        if not self.path.is_file():
            raise VideoInputError(f"{self.given}: not a file")
        if self.path.stat().st_size == 0:
            raise VideoInputError(f"{self.given}: empty file (0 bytes)")
        # OpenCV's FFmpeg backend would open a still image as a one-frame "video".
        if cv2.haveImageReader(str(self.path)):
            raise VideoInputError(f"{self.given}: a still image, not a video")
        self._capture = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        if not self._capture.isOpened():
            raise VideoInputError(
                f"{self.given}: not a video OpenCV can decode (unsupported format or corrupt data)"
            )
        capture = self._capture
        self.fps_container = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        self.width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.codec = _fourcc(capture.get(cv2.CAP_PROP_FOURCC))
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        self.container_frames = int(count) if math.isfinite(count) and count > 0 else 0
        self._buffer = [self._read() for _ in range(2)]
        if self._buffer[0] is None:
            raise VideoInputError(f"{self.given}: no decodable video frames (corrupt data?)")
        if self._buffer[1] is None:
            raise VideoInputError(f"{self.given}: a video needs at least 2 frames, it has 1")
        frame = self._buffer[0][0]
        self.height, self.width = frame.shape[:2]

    def _read(self) -> tuple[np.ndarray, float] | None:
        import cv2

        ok, frame = self._capture.read()
        if not ok or frame is None:
            return None
        # After a read, POS_MSEC is the presentation time of the frame just decoded.
        return frame, float(self._capture.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0

    def frames(self) -> Iterator[tuple[np.ndarray, float]]:
        """(BGR frame, container timestamp in s) for every frame, once."""
        while self._buffer:
            yield self._buffer.pop(0)
        while (item := self._read()) is not None:
            yield item
        self._capture.release()

    def close(self) -> None:
        self._capture.release()


def _portable(given: str) -> str:
    """The video's path as recorded: relative to the repository when inside it, so that the
    landmarks file does not depend on where the checkout lies."""
    from exoadapt.paths import REPO_ROOT

    resolved = Path(given).resolve()
    return str(resolved.relative_to(REPO_ROOT)) if resolved.is_relative_to(REPO_ROOT) else given


def _timestamps(container: Sequence[float], fps: float) -> tuple[np.ndarray, str, float]:
    """Container timestamps if they increase, else frame index / fps; and the fps used."""
    stamps = np.asarray(container, dtype=float)
    good = len(stamps) >= 2 and np.isfinite(stamps).all() and np.all(np.diff(stamps) > 0)
    if good and not (math.isfinite(fps) and fps > 0):
        fps = 1.0 / float(np.median(np.diff(stamps)))
    if not (math.isfinite(fps) and fps > 0):
        raise VideoInputError("no frame rate in the container and no usable timestamps")
    if good:
        return stamps, "container", fps
    return np.arange(len(stamps)) / fps, "frame_index/fps", fps


# --------------------------------------------------------------------------- geometry


def _landmark_box(image: np.ndarray) -> tuple[float, float, float, float] | None:
    """The person's box from its (33, 3) full-frame normalised landmarks, padded a little
    (the landmarks stop at the eyes and the heels), clipped to the frame."""
    x0, y0 = image[:, 0].min(), image[:, 1].min()
    x1, y1 = image[:, 0].max(), image[:, 1].max()
    pad_x, pad_y = 0.05 * (x1 - x0), 0.05 * (y1 - y0)
    box = (
        max(0.0, float(x0 - pad_x)),
        max(0.0, float(y0 - 2 * pad_y)),
        min(1.0, float(x1 + pad_x)),
        min(1.0, float(y1 + pad_y)),
    )
    return box if box[2] > box[0] and box[3] > box[1] else None


def _square_crop(box: Sequence[float], width: int, height: int, scale: float):
    """Pixel origin and side of a square crop around a normalised box."""
    cx, cy = (box[0] + box[2]) / 2 * width, (box[1] + box[3]) / 2 * height
    side = max((box[2] - box[0]) * width, (box[3] - box[1]) * height) * scale
    # math.floor, not round: under numpy 1.x round() of a numpy float stays a float.
    side = math.floor(max(side, MIN_CROP_PX) + 0.5)
    return math.floor(cx - side / 2 + 0.5), math.floor(cy - side / 2 + 0.5), side


def _cut(
    frame: np.ndarray,
    x0: int,
    y0: int,
    side: int,
    keep: Sequence[float],
    grey_out: Sequence[Sequence[float]],
) -> np.ndarray:
    """RGB square crop of the frame (grey beyond its edges), with the boxes of other people
    greyed except where they overlap the box to keep."""
    height, width = frame.shape[:2]
    crop = np.full((side, side, 3), GREY, dtype=np.uint8)
    fx0, fy0, fx1, fy1 = max(x0, 0), max(y0, 0), min(x0 + side, width), min(y0 + side, height)
    if fx1 > fx0 and fy1 > fy0:
        crop[fy0 - y0 : fy1 - y0, fx0 - x0 : fx1 - x0] = frame[fy0:fy1, fx0:fx1]
    if grey_out:
        mask = np.zeros((side, side), dtype=bool)
        for box in grey_out:
            bx0, by0, bx1, by1 = _pixel_box(box, width, height, x0, y0, side)
            mask[by0:by1, bx0:bx1] = True
        kx0, ky0, kx1, ky1 = _pixel_box(keep, width, height, x0, y0, side)
        mask[ky0:ky1, kx0:kx1] = False
        crop[mask] = GREY
    return crop


def _pixel_box(box, width, height, x0, y0, side) -> tuple[int, int, int, int]:
    def clamp(value: float) -> int:
        return min(max(math.floor(value + 0.5), 0), side)

    return (
        clamp(box[0] * width - x0),
        clamp(box[1] * height - y0),
        clamp(box[2] * width - x0),
        clamp(box[3] * height - y0),
    )


def _tiles(width: int, height: int) -> list[tuple[int, int, int]]:
    """Overlapping square tiles (x0, y0, side) covering the frame, for the face detector."""
    side = max(int(min(width, height) * TILE_FRACTION), 1)
    step = max(int(side * 0.8), 1)

    def starts(length: int) -> list[int]:
        if length <= side:
            return [0]
        count = math.ceil((length - side) / step) + 1
        return [round(k * (length - side) / (count - 1)) for k in range(count)]

    return [(x, y, side) for y in starts(height) for x in starts(width)]


# --------------------------------------------------------------------------- models


@dataclass
class PoseResult:
    world: np.ndarray  # (33, 3) metres
    image: np.ndarray  # (33, 3) normalised to the full frame
    visibility: np.ndarray  # (33,)
    box: tuple[float, float, float, float]
    source_pass: int


class Models:
    """The legacy mediapipe solutions used, and a count of Pose calls."""

    def __init__(self, settings: EstimatorSettings) -> None:
        import mediapipe as mp

        self.version = mp.__version__
        pose = mp.solutions.pose
        self.full = pose.Pose(
            static_image_mode=False,
            model_complexity=MODEL_COMPLEXITY,
            smooth_landmarks=False,
            min_detection_confidence=settings.min_pose_detection,
        )
        self.static = pose.Pose(
            static_image_mode=True,
            model_complexity=MODEL_COMPLEXITY,
            min_detection_confidence=settings.min_pose_detection,
        )
        self.faces = mp.solutions.face_detection.FaceDetection(
            model_selection=1, min_detection_confidence=settings.min_face_score
        )
        self.pose_calls = 0
        self.face_calls = 0

    def close(self) -> None:
        for solution in (self.full, self.static, self.faces):
            solution.close()

    def _pose(self, solution, rgb: np.ndarray):
        self.pose_calls += 1
        return solution.process(rgb)

    def full_frame(self, rgb: np.ndarray) -> PoseResult | None:
        result = self._pose(self.full, rgb)
        return _pose_result(result, 0, 0, rgb.shape[1], rgb.shape[1], rgb.shape[0], FULL_FRAME)

    def in_crop(
        self,
        frame_bgr: np.ndarray,
        box: Sequence[float],
        grey_out: Sequence[Sequence[float]],
        scale: float = CROP_SCALE,
    ) -> PoseResult | None:
        import cv2

        height, width = frame_bgr.shape[:2]
        x0, y0, side = _square_crop(box, width, height, scale)
        crop = cv2.cvtColor(_cut(frame_bgr, x0, y0, side, box, grey_out), cv2.COLOR_BGR2RGB)
        result = self._pose(self.static, crop)
        return _pose_result(result, x0, y0, side, width, height, CROP)

    def face_boxes(self, rgb: np.ndarray) -> list[tuple[float, tuple[float, float, float, float]]]:
        """(score, normalised face box) from the whole frame and its tiles."""
        height, width = rgb.shape[:2]
        found = []
        windows = [(0, 0, width, height), *((x, y, s, s) for x, y, s in _tiles(width, height))]
        for x0, y0, w, h in windows:
            self.face_calls += 1
            result = self.faces.process(np.ascontiguousarray(rgb[y0 : y0 + h, x0 : x0 + w]))
            for detection in result.detections or []:
                rel = detection.location_data.relative_bounding_box
                box = (
                    (x0 + rel.xmin * w) / width,
                    (y0 + rel.ymin * h) / height,
                    (x0 + (rel.xmin + rel.width) * w) / width,
                    (y0 + (rel.ymin + rel.height) * h) / height,
                )
                if box[2] > box[0] and box[3] > box[1]:
                    found.append((float(detection.score[0]), box))
        return found


def _pose_result(result, x0, y0, side, width, height, source_pass) -> PoseResult | None:
    """Landmarks of a Pose result on a square crop at pixel (x0, y0) of the given side (or
    the full frame: side = width), converted to the full frame's normalised coordinates."""
    if result.pose_landmarks is None or result.pose_world_landmarks is None:
        return None
    local = np.array([(p.x, p.y, p.z) for p in result.pose_landmarks.landmark], dtype=float)
    world = np.array([(p.x, p.y, p.z) for p in result.pose_world_landmarks.landmark])
    visibility = np.array([p.visibility for p in result.pose_landmarks.landmark], dtype=float)
    if source_pass == FULL_FRAME:
        image = local
    else:
        # Normalised crop coordinates to pixels, then to the full frame; z is on the scale of
        # x (the crop's width), so it scales with x.
        image = np.empty_like(local)
        image[:, 0] = (x0 + local[:, 0] * side) / width
        image[:, 1] = (y0 + local[:, 1] * side) / height
        image[:, 2] = local[:, 2] * side / width
    if not (np.isfinite(image).all() and np.isfinite(world).all()):
        return None
    box = _landmark_box(image)
    if box is None:
        return None
    return PoseResult(world, image, visibility, box, source_pass)


def _body_from_face(face: Sequence[float], aspect: float) -> tuple[float, float, float, float]:
    """A generous body box below a face box (normalised; aspect = width / height)."""
    face_h = face[3] - face[1]
    face_w_y = (face[2] - face[0]) * aspect  # face width in units of the frame's height
    size = max(face_h, face_w_y)
    cx = (face[0] + face[2]) / 2
    half_width = BODY_WIDTH_FACES * size / 2 / aspect
    return (
        max(0.0, cx - half_width),
        max(0.0, face[1] - BODY_ABOVE_FACES * size),
        min(1.0, cx + half_width),
        min(1.0, face[1] + BODY_HEIGHT_FACES * size),
    )


def _inside(point: tuple[float, float], box: Sequence[float]) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


# --------------------------------------------------------------------------- estimation


def _scan(
    video: Video, models: Models, settings: EstimatorSettings, started: float
) -> tuple[list[Detection], list[PoseResult], list[float], Tracker]:
    """Pass 1: candidate detections of every frame, linked online into tracks."""
    import cv2

    aspect = video.width / video.height
    tracker = Tracker(max_gap_frames=settings.max_gap_frames, aspect=aspect)
    detections: list[Detection] = []
    results: list[PoseResult] = []
    stamps: list[float] = []
    area: dict[int, float] = {}  # summed box area of each track so far: crop priority
    tracking = False  # whether the full-frame Pose found somebody in the previous frame

    def add(frame: int, result: PoseResult, found: list[Detection]) -> None:
        score = float(np.mean(result.visibility))
        found.append(Detection(frame, result.box, score, len(results)))
        results.append(result)

    for frame, (bgr, stamp) in enumerate(video.frames()):
        stamps.append(stamp)
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        found: list[Detection] = []
        result = models.full_frame(rgb)
        was_tracking, tracking = tracking, result is not None
        if result is not None and not was_tracking:
            # Just found by Pose's detector: its first region of interest is coarse and the
            # landmarks often poor (legs drawn into what is below), so look again in a crop.
            again = models.in_crop(bgr, result.box, [])
            if again is not None and iou(again.box, result.box) > 0.3:
                result = again
        if result is not None:
            add(frame, result, found)
        predicted = tracker.predict(frame)
        targets = [
            box
            for track_id, box in sorted(
                predicted.items(), key=lambda kv: (-area.get(kv[0], 0), kv[0])
            )
            if not any(iou(box, d.box) > 0.3 for d in found)
        ]
        if frame % settings.discover_every == 0 or not predicted:
            known = [d.box for d in found] + list(predicted.values())
            for _, face in sorted(models.face_boxes(rgb), key=lambda item: -item[0]):
                centre = ((face[0] + face[2]) / 2, (face[1] + face[3]) / 2)
                body = _body_from_face(face, aspect)
                if any(_inside(centre, box) for box in known):
                    continue
                known.append(body)
                targets.append(body)
        for box in targets[: settings.max_crops]:
            if any(iou(box, d.box) > 0.5 for d in found):
                continue  # found meanwhile by an earlier crop
            result = models.in_crop(bgr, box, [d.box for d in found])
            if result is not None:
                add(frame, result, found)
        found = suppress_duplicates(found)
        for detection, track_id in zip(found, tracker.update(frame, found), strict=True):
            area[track_id] = area.get(track_id, 0.0) + (
                (detection.box[2] - detection.box[0]) * (detection.box[3] - detection.box[1])
            )
        detections.extend(found)
        if (frame + 1) % PROGRESS_EVERY == 0:
            LOG.info(
                "pass 1: frame %d, %d tracks, %d pose calls, %.1f s",
                frame + 1,
                len(tracker.tracks()),
                models.pose_calls,
                time.perf_counter() - started,
            )
    return detections, results, stamps, tracker


def _look_again(
    video_path: str | Path,
    models: Models,
    chosen: Track,
    detections: Sequence[Detection],
    frame_count: int,
    max_gap_frames: int,
) -> dict[int, PoseResult]:
    """Pass 2: the followed person in frames where pass 1 missed them, by a crop around the
    box interpolated between their detections (held beyond the ends, up to max_gap_frames)."""
    expected = predict_boxes(chosen, frame_count)
    first = max(chosen.first_frame - max_gap_frames, 0)
    last = min(chosen.last_frame + max_gap_frames, frame_count - 1)
    missing = set(range(first, last + 1)) - set(chosen.frames)
    if not missing:
        return {}
    LOG.info("pass 2: looking again in %d frames", len(missing))
    # Other people's boxes, frame by frame: greyed out in the crop, and a result that is one
    # of them is not the followed person. (The same Detection objects are in the track.)
    mine = {id(detection) for detection in chosen.detections}
    others: dict[int, list[tuple[float, ...]]] = {}
    for detection in detections:
        if id(detection) not in mine:
            others.setdefault(detection.frame, []).append(detection.box)
    video = Video(video_path)
    aspect = video.width / video.height
    found: dict[int, PoseResult] = {}
    try:
        for frame, (bgr, _) in enumerate(video.frames()):
            if frame > last:
                break
            if frame not in missing:
                continue
            target = tuple(float(value) for value in expected[frame])
            other_boxes = others.get(frame, [])
            result = models.in_crop(bgr, target, other_boxes)
            if (
                result is not None
                and centre_distance(target, result.box, aspect) <= 1.0
                and not any(iou(result.box, other) > 0.5 for other in other_boxes)
            ):
                found[frame] = result
    finally:
        video.close()
    return found


@dataclass
class _Scanned:
    """Pass 1 over a whole video, checked: what every output is made from."""

    video: Video
    detections: list[Detection]
    results: list[PoseResult]
    timestamps: np.ndarray
    stamp_source: str
    fps: float
    tracks: list[Track]

    @property
    def frame_count(self) -> int:
        return len(self.timestamps)


def _scan_video(
    video_path: str | Path, models: Models, settings: EstimatorSettings, started: float
) -> _Scanned:
    """Open and scan the video; refuse a truncated one, one without a usable frame rate and
    one with nobody in it (VideoInputError naming the file)."""
    video = Video(video_path)
    given = video.given
    try:
        detections, results, container_stamps, tracker = _scan(video, models, settings, started)
    finally:
        video.close()
    frame_count = len(container_stamps)
    # FFmpeg decodes what it can of a cut-off file and only warns; a container that
    # announced more frames than could be decoded is refused. (Some containers estimate
    # the count from the duration, hence the small tolerance.)
    expected = video.container_frames
    if expected and frame_count < expected - max(2, round(0.02 * expected)):
        raise VideoInputError(
            f"{given}: decoded only {frame_count} of the {expected} frames the container "
            "announces (truncated or corrupt file)"
        )
    try:
        timestamps, stamp_source, fps = _timestamps(container_stamps, video.fps_container)
    except VideoInputError as error:
        raise VideoInputError(f"{given}: {error}") from None
    tracks = tracker.tracks()
    if not tracks:
        raise VideoInputError(f"{given}: no person found in {frame_count} frames")
    return _Scanned(video, detections, results, timestamps, stamp_source, fps, tracks)


def _meta(scanned: _Scanned, models: Models, settings: EstimatorSettings) -> dict[str, Any]:
    import cv2

    video = scanned.video
    return {
        "video": {
            "path": _portable(video.given),
            "sha256": _sha256(video.path),
            "fps": scanned.fps,
            "fps_container": video.fps_container,
            "width": video.width,
            "height": video.height,
            "codec": video.codec,
            "frame_count": scanned.frame_count,
            "container_frame_count": video.container_frames,
            "timestamp_source": scanned.stamp_source,
        },
        "estimator": {
            "name": "mediapipe.solutions.pose",
            "mediapipe_version": models.version,
            "opencv_version": cv2.__version__,
            "model_complexity": MODEL_COMPLEXITY,
            "smooth_landmarks": False,
            "face_detector": "mediapipe.solutions.face_detection, model_selection=1",
            **settings.to_dict(),
            "pose_calls": models.pose_calls,
            "face_detector_calls": models.face_calls,
        },
        "tracks": [track.summary() for track in scanned.tracks],
    }


@dataclass
class _PersonArrays:
    world: np.ndarray
    image: np.ndarray
    visibility: np.ndarray
    box: np.ndarray
    source_pass: np.ndarray


def _person(
    scanned: _Scanned, track: Track, video_path: str | Path, models: Models, max_gap: int
) -> tuple[_PersonArrays, int]:
    """One track's landmarks in every frame (pass 1's, then pass 2's in its gaps), and how
    many frames pass 2 found."""
    frames = scanned.frame_count
    arrays = _PersonArrays(
        world=np.full((frames, BLAZEPOSE_LANDMARKS, 3), np.nan),
        image=np.full((frames, BLAZEPOSE_LANDMARKS, 3), np.nan),
        visibility=np.full((frames, BLAZEPOSE_LANDMARKS), np.nan),
        box=np.full((frames, 4), np.nan),
        source_pass=np.full(frames, NOT_FOUND, dtype=np.int8),
    )

    def put(frame: int, result: PoseResult) -> None:
        arrays.world[frame], arrays.image[frame] = result.world, result.image
        arrays.visibility[frame] = result.visibility
        arrays.box[frame], arrays.source_pass[frame] = result.box, result.source_pass

    for detection in track.detections:
        put(detection.frame, scanned.results[detection.landmark_index])
    again = _look_again(video_path, models, track, scanned.detections, frames, max_gap)
    for frame, result in again.items():
        put(frame, result)
    return arrays, len(again)


def estimate_video(
    video_path: str | Path,
    out_path: str | Path,
    rule: TrackRule | None = None,
    max_gap_frames: int = 15,
    discover_every: int = 5,
    max_crops: int = 2,
) -> VideoLandmarks:
    """Estimate the followed person's landmarks in a video and write them (atomically).

    Raises VideoInputError (message naming the file) for input it refuses; then nothing is
    written.
    """
    rule = rule or TrackRule()
    settings = EstimatorSettings(max_gap_frames, discover_every, max_crops)
    if max_gap_frames < 0 or discover_every < 1 or max_crops < 0:
        raise ValueError(f"bad settings {settings}")
    started = time.perf_counter()
    models = Models(settings)
    try:
        scanned = _scan_video(video_path, models, settings, started)
        given, tracks = scanned.video.given, scanned.tracks
        chosen = choose_track(tracks, rule, scanned.timestamps)
        if chosen is None:
            raise VideoInputError(
                f"{given}: no person matches the track rule {rule.to_dict()} "
                f"({len(tracks)} tracks found)"
            )
        person, pass2_found = _person(scanned, chosen, video_path, models, max_gap_frames)
        source_pass = person.source_pass
        meta = {
            **_meta(scanned, models, settings),
            "track_rule": rule.to_dict(),
            "chosen_track_id": chosen.id,
            "frames_found": {
                "full_frame": int((source_pass == FULL_FRAME).sum()),
                "crop": int((source_pass == CROP).sum()),
                "pass2_crop": pass2_found,
                "not_found": int((source_pass == NOT_FOUND).sum()),
            },
        }
        landmarks = VideoLandmarks(
            timestamps_s=scanned.timestamps,
            world=person.world,
            image=person.image,
            visibility=person.visibility,
            box=person.box,
            source_pass=source_pass,
            meta=meta,
        )
        write_landmarks(landmarks, out_path)
        wall = time.perf_counter() - started
        frame_count = scanned.frame_count
        LOG.info(
            "%s: %d frames in %.1f s (%.1f frames/s), %d tracks, followed track %d found in "
            "%d frames (%d full frame, %d crop, %d by pass 2), %.2f pose calls a frame -> %s",
            given,
            frame_count,
            wall,
            frame_count / wall,
            len(tracks),
            chosen.id,
            int(landmarks.found.sum()),
            meta["frames_found"]["full_frame"],
            meta["frames_found"]["crop"],
            pass2_found,
            models.pose_calls / frame_count,
            out_path,
        )
        return landmarks
    finally:
        models.close()


def estimate_people(
    video_path: str | Path,
    out_path: str | Path,
    min_track_frames: int = 10,
    max_gap_frames: int = 15,
    discover_every: int = 5,
    max_crops: int = 2,
) -> PeopleLandmarks:
    """Every person's landmarks in a video (each track detected in at least
    ``min_track_frames`` frames, gaps filled by pass 2 as for the followed person), written
    atomically: what multi-view association needs from each view."""
    settings = EstimatorSettings(max_gap_frames, discover_every, max_crops)
    if max_gap_frames < 0 or discover_every < 1 or max_crops < 0 or min_track_frames < 1:
        raise ValueError(f"bad settings {settings}, min_track_frames {min_track_frames}")
    started = time.perf_counter()
    models = Models(settings)
    try:
        scanned = _scan_video(video_path, models, settings, started)
        kept = [t for t in scanned.tracks if len(t.detections) >= min_track_frames]
        if not kept:
            raise VideoInputError(
                f"{scanned.video.given}: nobody detected in {min_track_frames} frames or more "
                f"({len(scanned.tracks)} shorter tracks)"
            )
        people = [_person(scanned, t, video_path, models, max_gap_frames) for t in kept]
        stack = lambda name: np.stack([getattr(p, name) for p, _ in people])  # noqa: E731
        landmarks = PeopleLandmarks(
            timestamps_s=scanned.timestamps,
            track_ids=np.array([t.id for t in kept], dtype=np.int32),
            world=stack("world"),
            image=stack("image"),
            visibility=stack("visibility"),
            box=stack("box"),
            source_pass=stack("source_pass"),
            meta={
                **_meta(scanned, models, settings),
                "min_track_frames": min_track_frames,
                "pass2_found": {str(t.id): n for t, (_, n) in zip(kept, people, strict=True)},
            },
        )
        write_people(landmarks, out_path)
        LOG.info(
            "%s: %d frames in %.1f s, %d of %d tracks kept -> %s",
            scanned.video.given,
            scanned.frame_count,
            time.perf_counter() - started,
            len(kept),
            len(scanned.tracks),
            out_path,
        )
        return landmarks
    finally:
        models.close()


# --------------------------------------------------------------------------- command line


@contextlib.contextmanager
def _native_stderr_captured(enabled: bool) -> Iterator[Any]:
    """Send what native libraries print on fd 2 (FFmpeg, OpenCV, TFLite, glog) to a temporary
    file, and give back a text stream on the real stderr for our own messages."""
    if not enabled:
        yield sys.stderr
        return
    sys.stderr.flush()
    saved = os.dup(2)
    stream = os.fdopen(os.dup(saved), "w", buffering=1)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield stream
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            stream.close()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m exoadapt.video.estimate",
        description="BlazePose landmarks of the followed person in a video, to a landmarks "
        "file (exoadapt.video.landmarks). Runs in .venv-pose.",
    )
    parser.add_argument("video", help="video file (any container/codec OpenCV decodes)")
    parser.add_argument("out", help="landmarks file to write (.npz)")
    parser.add_argument(
        "--rule",
        choices=["largest", "central", "longest"],
        default="largest",
        help="person to follow: largest summed box area (default), most central, or "
        "detected in the most frames",
    )
    parser.add_argument(
        "--region",
        nargs=4,
        type=float,
        metavar=("X0", "Y0", "X1", "Y1"),
        help="only people whose median box centre lies in this normalised box",
    )
    parser.add_argument(
        "--time-window",
        nargs=2,
        type=float,
        metavar=("T0", "T1"),
        help="only detections between these times (s) count",
    )
    parser.add_argument(
        "--max-gap-frames",
        type=int,
        metavar="N",
        default=15,
        help="a track survives this many frames without a detection (default 15)",
    )
    parser.add_argument(
        "--discover-every",
        type=int,
        metavar="N",
        default=5,
        help="look for new people with the face detector every N frames (default 5)",
    )
    parser.add_argument(
        "--max-crops",
        type=int,
        default=2,
        metavar="N",
        help="crop Pose calls per frame (default 2)",
    )
    parser.add_argument(
        "--people",
        action="store_true",
        help="write every person detected in at least --min-track-frames frames (a people "
        "file for multi-view association) instead of the followed one; the rule, region "
        "and time window do not apply",
    )
    parser.add_argument(
        "--min-track-frames",
        type=int,
        default=10,
        metavar="N",
        help="with --people: the fewest frames a person is detected in (default 10)",
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="let OpenCV and mediapipe print their own messages",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        rule = TrackRule(args.rule, args.region, args.time_window)
    except ValueError as error:
        parser.error(str(error))
    if args.max_gap_frames < 0 or args.discover_every < 1 or args.max_crops < 0:
        parser.error("--max-gap-frames and --max-crops must be >= 0, --discover-every >= 1")
    if args.min_track_frames < 1:
        parser.error("--min-track-frames must be >= 1")
    with _native_stderr_captured(not args.verbose) as stream:
        handler = logging.StreamHandler(stream)
        handler.setFormatter(logging.Formatter("estimate: %(message)s"))
        LOG.addHandler(handler)
        LOG.setLevel(logging.INFO)
        LOG.propagate = False
        try:
            if args.people:
                estimate_people(
                    args.video,
                    args.out,
                    min_track_frames=args.min_track_frames,
                    max_gap_frames=args.max_gap_frames,
                    discover_every=args.discover_every,
                    max_crops=args.max_crops,
                )
            else:
                estimate_video(
                    args.video,
                    args.out,
                    rule,
                    max_gap_frames=args.max_gap_frames,
                    discover_every=args.discover_every,
                    max_crops=args.max_crops,
                )
        except VideoInputError as error:
            LOG.error("error: %s", error)
            return 2
        finally:
            LOG.removeHandler(handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
