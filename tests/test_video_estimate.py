"""The pose estimator (exoadapt.video.estimate), run in .venv-pose as a subprocess.

The geometry helpers are numpy-only and are tested here directly; everything that needs
OpenCV and mediapipe runs the estimator's command line with the pose environment's Python.
The Sports2D demo is estimated once per session (about 20 s on two cores).
"""

from __future__ import annotations

import hashlib
import os
import random
import subprocess
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from exoadapt.paths import REPO_ROOT
from exoadapt.video import estimate
from exoadapt.video.landmarks import CROP, FULL_FRAME, NOT_FOUND, read_landmarks

POSE_PYTHON = REPO_ROOT / ".venv-pose" / "bin" / "python"
DEMO = REPO_ROOT / "resources" / "video_sports2d" / "demo.mp4"
needs_pose_env = pytest.mark.skipif(
    not POSE_PYTHON.exists(),
    reason=f"the pose environment is missing ({POSE_PYTHON}); create it with `make setup`",
)


def run_estimator(*args: str | Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT / "src")}
    return subprocess.run(
        [str(POSE_PYTHON), "-m", "exoadapt.video.estimate", *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        cwd=REPO_ROOT,
    )


# --------------------------------------------------------------------------- numpy-only parts


def _fake_result(local: np.ndarray) -> SimpleNamespace:
    points = [SimpleNamespace(x=x, y=y, z=z, visibility=0.9) for x, y, z in local]
    return SimpleNamespace(
        pose_landmarks=SimpleNamespace(landmark=points),
        pose_world_landmarks=SimpleNamespace(landmark=points),
    )


def test_crop_landmarks_are_converted_to_the_full_frame():
    # A 400 px crop whose left part lies outside a 1000 x 500 frame.
    local = np.tile([[0.5, 0.25, 0.1]], (33, 1))
    local[0] = (0.0, 0.0, 0.0)
    local[1] = (1.0, 1.0, -0.2)
    result = estimate._pose_result(_fake_result(local), -100, 50, 400, 1000, 500, CROP)
    np.testing.assert_allclose(result.image[0], [-0.1, 0.1, 0.0])
    np.testing.assert_allclose(result.image[1], [0.3, 0.9, -0.08])  # z scales like x
    np.testing.assert_allclose(result.image[2], [0.1, 0.3, 0.04])
    assert result.box[0] == 0.0 and result.box[2] == pytest.approx(0.3 + 0.02)  # clipped, padded
    full = estimate._pose_result(_fake_result(local), 0, 0, 1000, 1000, 500, FULL_FRAME)
    np.testing.assert_allclose(full.image, local)


def test_crop_is_square_grey_outside_the_frame_and_greys_out_other_people():
    frame = np.full((100, 200, 3), 7, dtype=np.uint8)
    keep = (0.1, 0.2, 0.3, 0.8)
    other = (0.2, 0.0, 0.6, 1.0)  # overlaps the kept box: the overlap stays visible
    crop = estimate._cut(frame, -20, -10, 160, keep, [other])
    assert crop.shape == (160, 160, 3)
    assert (crop[:10] == estimate.GREY).all() and (crop[:, :20] == estimate.GREY).all()
    assert (crop[30:90, 40:60] == 7).all()  # the kept box (frame x 20..60, y 20..80)
    assert (crop[30:90, 80:140] == estimate.GREY).all()  # the other person beyond it
    assert (crop[95:105, 40:50] == 7).all()  # neither


def test_square_crop_has_a_minimum_size_and_is_centred():
    x0, y0, side = estimate._square_crop((0.5, 0.5, 0.51, 0.52), 1000, 500, 1.5)
    assert side == estimate.MIN_CROP_PX
    assert (x0 + side / 2, y0 + side / 2) == pytest.approx((505, 255), abs=1)


def test_face_tiles_cover_the_frame():
    width, height = 1768, 994
    covered = np.zeros((height, width), dtype=bool)
    for x0, y0, side in estimate._tiles(width, height):
        assert x0 >= 0 and y0 >= 0 and x0 + side <= width and y0 + side <= height
        covered[y0 : y0 + side, x0 : x0 + side] = True
    assert covered.all()


def test_body_box_lies_below_the_face():
    body = estimate._body_from_face((0.45, 0.1, 0.47, 0.13), aspect=16 / 9)
    assert body[1] < 0.1 and body[3] > 0.4 and body[0] < 0.45 and body[2] > 0.47


def test_timestamps_fall_back_to_frame_index_over_fps():
    stamps, source, fps = estimate._timestamps([0.0, 0.04, 0.08], 25.0)
    assert source == "container" and fps == 25.0
    stamps, source, fps = estimate._timestamps([0.0, 0.0, 0.0], 25.0)
    assert source == "frame_index/fps"
    np.testing.assert_allclose(stamps, [0.0, 0.04, 0.08])
    _, _, fps = estimate._timestamps([0.0, 0.1, 0.2], 0.0)
    assert fps == pytest.approx(10.0)
    with pytest.raises(estimate.VideoInputError, match="no frame rate"):
        estimate._timestamps([0.0, 0.0], 0.0)


# --------------------------------------------------------------------------- the demo video


@pytest.fixture(scope="module")
def demo(sports2d_estimate):
    result, out = sports2d_estimate  # run once per session (tests/conftest.py)
    return result, read_landmarks(out)


@needs_pose_env
def test_demo_follows_the_jumping_jack_man(demo):
    _, landmarks = demo
    found = landmarks.found[:85]  # jumping jacks on the box
    assert found.mean() >= 0.9
    box = landmarks.box[:85][found]
    centre_x, centre_y = (box[:, 0] + box[:, 2]) / 2, (box[:, 1] + box[:, 3]) / 2
    # Upper middle of the image, standing on the box (its top is at y = 0.46); the walker
    # passes in the lower half.
    assert np.all((centre_x > 0.25) & (centre_x < 0.5))
    assert np.all(centre_y < 0.45)
    assert np.median(box[:, 1]) < 0.15 and np.median(box[:, 3]) < 0.55
    meta = landmarks.meta
    chosen = next(t for t in meta["tracks"] if t["id"] == meta["chosen_track_id"])
    assert chosen["first_frame"] <= 5 and chosen["last_frame"] >= 120


@needs_pose_env
def test_demo_finds_the_walker_as_another_track(demo):
    _, landmarks = demo
    walkers = [
        track
        for track in landmarks.meta["tracks"]
        if track["id"] != landmarks.meta["chosen_track_id"]
        and track["median_box"][1] > 0.45
        and track["frames_detected"] >= 100
    ]
    assert walkers, landmarks.meta["tracks"]


@needs_pose_env
def test_demo_timestamps_and_meta(demo):
    result, landmarks = demo
    assert landmarks.frame_count == 230
    np.testing.assert_allclose(np.diff(landmarks.timestamps_s), 1 / 30, atol=1e-6)
    assert landmarks.timestamps_s[0] == pytest.approx(0.0)
    video = landmarks.meta["video"]
    assert video["path"] == "resources/video_sports2d/demo.mp4"  # as given
    assert video["sha256"] == hashlib.sha256(DEMO.read_bytes()).hexdigest()
    assert (video["width"], video["height"], video["fps"]) == (1768, 994, 30.0)
    assert video["codec"] == "VP90" and video["timestamp_source"] == "container"
    estimator = landmarks.meta["estimator"]
    assert estimator["model_complexity"] == 1 and estimator["mediapipe_version"]
    assert estimator["pose_calls"] <= 3 * landmarks.frame_count
    assert landmarks.meta["track_rule"] == {
        "rule": "largest",
        "region": None,
        "time_window_s": None,
    }
    assert "pass 1: frame 50" in result.stderr and "frames/s" in result.stderr


@needs_pose_env
def test_demo_landmarks_are_consistent(demo):
    _, landmarks = demo
    found = landmarks.found
    assert set(np.unique(landmarks.source_pass)) <= {NOT_FOUND, FULL_FRAME, CROP}
    assert np.isnan(landmarks.world[~found]).all() and np.isnan(landmarks.box[~found]).all()
    assert np.isfinite(landmarks.image[found]).all()
    # World landmarks are metres about the hips' midpoint.
    hips = landmarks.world[found][:, [23, 24]].mean(axis=1)
    assert np.abs(hips).max() < 0.1
    assert np.abs(landmarks.world[found]).max() < 1.5
    # Where the source changes between neighbouring frames (full frame <-> crop), the image
    # landmarks do not jump: crop coordinates were converted to the full frame.
    passes = landmarks.source_pass
    switches = [
        t
        for t in range(len(passes) - 1)
        if found[t] and found[t + 1] and passes[t] != passes[t + 1]
    ]
    for t in switches:
        jump = np.abs(landmarks.image[t + 1, :, :2] - landmarks.image[t, :, :2])
        assert np.median(jump) < 0.03, t


# --------------------------------------------------------------------------- bad input

MAKE_VIDEOS = textwrap.dedent(
    """
    import sys, cv2, numpy as np
    folder = sys.argv[1]
    def write(name, frames):
        writer = cv2.VideoWriter(f"{folder}/{name}", cv2.VideoWriter_fourcc(*"MJPG"), 10,
                                 (160, 120))
        for k in range(frames):
            ramp = (np.linspace(0, 255, 160)[None, :, None] + 6 * k) % 256
            writer.write(np.ascontiguousarray(np.broadcast_to(ramp, (120, 160, 3)), np.uint8))
        writer.release()
    write("gradient.avi", 40)  # 4 s of a moving gradient: no person
    write("one_frame.avi", 1)
    cv2.imwrite(f"{folder}/still.png", np.full((120, 160, 3), 90, np.uint8))
    """
)


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory) -> Path:
    if not POSE_PYTHON.exists():
        pytest.skip(f"the pose environment is missing ({POSE_PYTHON})")
    folder = tmp_path_factory.mktemp("bad")
    subprocess.run([str(POSE_PYTHON), "-c", MAKE_VIDEOS, str(folder)], check=True)
    (folder / "empty.mp4").write_bytes(b"")
    (folder / "garbage.mp4").write_bytes(random.Random(0).randbytes(50_000))
    (folder / "text.mp4").write_text("this is not a video\n" * 100)
    (folder / "still.mp4").write_bytes((folder / "still.png").read_bytes())
    (folder / "truncated.mp4").write_bytes(DEMO.read_bytes()[:65_536])
    (folder / "cut_off.mp4").write_bytes(DEMO.read_bytes()[:1_500_000])  # 78 of 230 frames
    return folder


@needs_pose_env
@pytest.mark.parametrize(
    ("name", "phrase"),
    [
        ("missing.mp4", "file not found"),
        ("empty.mp4", "empty file"),
        ("garbage.mp4", "not a video OpenCV can decode"),
        ("text.mp4", "not a video OpenCV can decode"),
        ("truncated.mp4", "no decodable video frames"),
        ("cut_off.mp4", "decoded only 78 of the 230 frames"),
        ("still.png", "a still image"),
        ("still.mp4", "a still image"),
        ("one_frame.avi", "at least 2 frames"),
        ("gradient.avi", "no person found"),
    ],
)
def test_bad_input_fails_with_a_last_line_naming_the_file(bad_inputs, tmp_path, name, phrase):
    video, out = bad_inputs / name, tmp_path / "out" / "landmarks.npz"
    result = run_estimator(video, out, timeout=120)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    # Progress lines may come first; the last line alone says what is wrong.
    assert all(line.startswith("estimate: pass") for line in lines[:-1]), result.stderr
    assert str(video) in lines[-1] and phrase in lines[-1], lines[-1]
    assert not out.exists() and not (out.parent.exists() and any(out.parent.iterdir()))


@needs_pose_env
def test_help():
    result = run_estimator("--help", timeout=60)
    assert result.returncode == 0
    assert result.stdout.startswith("usage: python -m exoadapt.video.estimate")


@needs_pose_env
def test_a_view_with_nobody_in_it_fails_in_people_mode_too(bad_inputs, tmp_path):
    video, out = bad_inputs / "gradient.avi", tmp_path / "people.npz"
    result = run_estimator(video, out, "--people", timeout=120)
    assert result.returncode == 2
    last = [line for line in result.stderr.splitlines() if line.strip()][-1]
    assert str(video) in last and "no person found" in last, last
    assert not out.exists()
