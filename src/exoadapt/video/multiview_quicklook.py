"""Quick looks of a multi-view reconstruction (rule multiview_quicklook).

- A contact sheet: a few frames (rows) of every view (columns), the followed person's 2D
  detections as dots and the triangulated skeleton projected back into the view as lines
  (the subject's left blue, right red): where the two part, the views disagree.
- The elbow flexion over time: triangulated from every view, and from each view alone
  (its BlazePose world landmarks, the monocular path's input), per arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from exoadapt.io import atomic_write_with
from exoadapt.video.blazepose import LANDMARK
from exoadapt.video.calibration import CameraCalibration
from exoadapt.video.contact_sheet import BONES, bone_colour
from exoadapt.video.multiview import Reconstruction, View
from exoadapt.video.multiview_run import ARMS, elbow_flexion_deg, monocular_world

DETECTION = (44, 160, 44)  # BGR green
TILE_HEIGHT = 360


def _frames(path: Path, wanted: Sequence[int]) -> dict[int, np.ndarray]:
    import cv2

    capture, frames, index = cv2.VideoCapture(str(path)), {}, 0
    try:
        while len(frames) < len(wanted):
            ok, frame = capture.read()
            if not ok:
                break
            if index in wanted:
                frames[index] = frame
            index += 1
    finally:
        capture.release()
    return frames


def contact_sheet(
    videos: Sequence[Path],
    views: Sequence[View],
    calibration: CameraCalibration,
    person: Reconstruction,
    frames: Sequence[int],
    out: Path,
    offsets: Sequence[int] | None = None,
) -> None:
    """The sheet (module doc) of ``frames`` (of the aligned views; ``offsets``: each
    video's first aligned frame) to ``out`` (PNG)."""
    import cv2

    shifts = offsets or [0] * len(views)
    # Each video decoded once, for every frame of the sheet.
    decoded = [
        _frames(video, [frame + shift for frame in frames])
        for video, shift in zip(videos, shifts, strict=True)
    ]
    rows = []
    for frame_index in frames:
        tiles = []
        for images, view, camera, track_ids, shift in zip(
            decoded, views, calibration.cameras, person.tracks, shifts, strict=True
        ):
            image = images.get(frame_index + shift)
            if image is None:
                image = np.zeros((camera.height, camera.width, 3), np.uint8)
            else:
                image = image.copy()
            points = person.points[frame_index]
            known = np.isfinite(points).all(axis=1)
            projected = np.full((len(points), 2), np.nan)
            projected[known] = camera.project(points[known])
            scale = max(1, round(image.shape[0] / 900))
            for a, b in BONES:
                pa, pb = projected[LANDMARK[a]], projected[LANDMARK[b]]
                if np.isfinite(pa).all() and np.isfinite(pb).all():
                    start, end = tuple(int(v) for v in pa), tuple(int(v) for v in pb)
                    cv2.line(image, start, end, bone_colour(a, b), 3 * scale, cv2.LINE_AA)
            pixels = view.pixels()
            for track in track_ids:
                k = int(np.flatnonzero(view.people.track_ids == track)[0])
                for x, y in pixels[k, frame_index]:
                    if np.isfinite(x) and np.isfinite(y):
                        cv2.circle(image, (int(x), int(y)), 4 * scale, DETECTION, -1)
            label = f"{camera.name} frame {frame_index}"
            white = (255, 255, 255)
            origin = (10, 40 * scale)
            cv2.putText(image, label, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, white, 2 * scale)
            width = round(image.shape[1] * TILE_HEIGHT / image.shape[0])
            tiles.append(cv2.resize(image, (width, TILE_HEIGHT), interpolation=cv2.INTER_AREA))
        rows.append(np.hstack(tiles))
    ok, encoded = cv2.imencode(".png", np.vstack(rows))
    if not ok:
        raise OSError(f"{out}: OpenCV could not encode the sheet")
    atomic_write_with(out, lambda path: path.write_bytes(encoded.tobytes()))


def elbow_plot(
    views: Sequence[View],
    person: Reconstruction,
    fps: float,
    out: Path,
    dpi: int = 120,
) -> None:
    """The elbow flexion over time (module doc) to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    triangulated = elbow_flexion_deg(person.points)
    times = np.arange(person.points.shape[0]) / fps
    figure, axes = plt.subplots(1, len(ARMS), figsize=(10, 3.4), sharey=True)
    for axis, arm in zip(axes, ARMS, strict=True):
        for view, track_ids in zip(views, person.tracks, strict=True):
            flexion = elbow_flexion_deg(monocular_world(view, track_ids))[arm]
            axis.plot(times, flexion, lw=0.9, alpha=0.7, label=f"{view.camera} alone")
        axis.plot(times, triangulated[arm], color="black", lw=2.0, label="all views")
        axis.set_title(f"{arm} elbow")
        axis.set_xlabel("time (s)")
    axes[0].set_ylabel("flexion (deg, 0 straight)")
    axes[-1].legend(fontsize=7, loc="best")
    figure.tight_layout()

    def save(path: Path) -> None:
        figure.savefig(path, dpi=dpi, format="png")

    try:
        atomic_write_with(out, save)
    finally:
        plt.close(figure)
