"""A contact sheet of a video with the followed person's landmarks drawn on (pose env).

Runs in .venv-pose (OpenCV): ``python -m exoadapt.video.contact_sheet VIDEO LANDMARKS OUT.png``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from exoadapt.video.blazepose import LANDMARK
from exoadapt.video.landmarks import CROP, NOT_FOUND, read_landmarks

BONES = [
    ("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"),
    ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("left_ear", "right_ear"),
]  # fmt: skip
# BGR: the subject's left in blue and right in red, as in the project's figures.
LEFT, RIGHT, MIDDLE, BOX = (180, 119, 31), (40, 39, 214), (80, 80, 80), (44, 160, 44)


def bone_colour(a: str, b: str) -> tuple[int, int, int]:
    if a.startswith("left") and b.startswith("left"):
        return LEFT
    if a.startswith("right") and b.startswith("right"):
        return RIGHT
    return MIDDLE


def draw(frame: np.ndarray, image_xy: np.ndarray, box: np.ndarray, label: str) -> np.ndarray:
    import cv2

    height, width = frame.shape[:2]
    scale = max(2, round(width / 400))
    if np.isfinite(box).all():
        x0, y0, x1, y1 = (box * [width, height, width, height]).astype(int)
        cv2.rectangle(frame, (x0, y0), (x1, y1), BOX, scale)
    if np.isfinite(image_xy).all():
        pixels = (image_xy[:, :2] * [width, height]).astype(int)
        for a, b in BONES:
            cv2.line(
                frame,
                tuple(pixels[LANDMARK[a]]),
                tuple(pixels[LANDMARK[b]]),
                bone_colour(a, b),
                scale + 1,
                cv2.LINE_AA,
            )
    font, size, thickness = cv2.FONT_HERSHEY_SIMPLEX, scale * 0.6, scale + 1
    (text_width, text_height), baseline = cv2.getTextSize(label, font, size, thickness)
    x, y = 8 * scale, 8 * scale + text_height
    # A dark band behind the label so that it reads on a bright sky.
    cv2.rectangle(
        frame,
        (x - 4 * scale, y - text_height - 4 * scale),
        (x + text_width + 4 * scale, y + baseline + 2 * scale),
        (0, 0, 0),
        -1,
    )
    cv2.putText(frame, label, (x, y), font, size, (255, 255, 255), thickness, cv2.LINE_AA)
    return frame


def contact_sheet(
    video: Path,
    landmarks_path: Path,
    out: Path,
    columns: int = 4,
    rows: int = 3,
    tile_width: int = 440,
) -> None:
    import cv2

    landmarks = read_landmarks(landmarks_path)
    wanted = set(np.linspace(0, landmarks.frame_count - 1, columns * rows).astype(int).tolist())
    capture = cv2.VideoCapture(str(video), cv2.CAP_FFMPEG)  # as the estimator decodes
    tiles, index = [], 0
    while len(tiles) < len(wanted):
        ok, frame = capture.read()
        if not ok:
            break
        if index in wanted:
            state = {NOT_FOUND: "not found", CROP: "re-detected"}.get(
                int(landmarks.source_pass[index]), "tracked"
            )
            label = f"frame {index}  {landmarks.timestamps_s[index]:.2f} s  {state}"
            frame = draw(frame, landmarks.image[index], landmarks.box[index], label)
            height = round(frame.shape[0] * tile_width / frame.shape[1])
            tiles.append(cv2.resize(frame, (tile_width, height), interpolation=cv2.INTER_AREA))
        index += 1
    capture.release()
    if not tiles:
        raise ValueError(f"{video}: no frames could be decoded for the contact sheet")
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    sheet = np.vstack([np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)])
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = out.with_name(f".{out.stem}.part.png")
    try:
        if not cv2.imwrite(str(temporary), sheet):
            raise OSError(f"{out}: could not write the contact sheet")
        temporary.replace(out)
    finally:
        temporary.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m exoadapt.video.contact_sheet",
        description="Draw the followed person's landmarks on frames of a video, tiled.",
    )
    parser.add_argument("video", type=Path)
    parser.add_argument("landmarks", type=Path, help="landmarks.npz from exoadapt.video.estimate")
    parser.add_argument("out", type=Path, help="PNG to write")
    args = parser.parse_args(argv)
    try:
        contact_sheet(args.video, args.landmarks, args.out)
    except Exception as error:  # one readable line for the rule's log
        print(f"FAILED: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
