"""Pose estimation speed on the Sports2D demo (230 frames, 1768 x 994), in .venv-pose, and
multi-view reconstruction on the Pose2Sim demo (4 views of 100 frames, 1088 x 1920).

This project: ``python -m exoadapt.video.estimate`` (several people found and tracked, the
followed one's landmarks written). Peer: mediapipe's legacy Pose alone in tracking mode on
the full frame, the single-person loop the estimator starts from; the ratio says what
finding and tracking several people costs. Both are timed as subprocesses from start to
exit (interpreter, imports and model loading included), median of 3 runs each.

Multi-view (``multiview_*``): the estimator's ``--people`` on every view, frames of all
views together per second of their summed wall time, against the same peer on every
view; and the reconstruction's own cost (``exoadapt.video.multiview.reconstruct``:
association under every reading of the calibration, the check, triangulation), per frame,
median of 5 runs in this process, with each landmark's views chosen over the clip (the
default) against frame-by-frame view dropping (``selection: per_frame``).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
POSE_PYTHON = REPO / ".venv-pose" / "bin" / "python"
DEMO = REPO / "resources" / "video_sports2d" / "demo.mp4"
MULTIVIEW = REPO / "resources" / "video_pose2sim_multiperson"
CAMERAS = ("cam01", "cam02", "cam03", "cam04")
REPEATS = 3
RECONSTRUCT_REPEATS = 5

PEER = """
import sys, cv2, mediapipe as mp
pose = mp.solutions.pose.Pose(static_image_mode=False, model_complexity=1,
                              smooth_landmarks=False)
capture, frames = cv2.VideoCapture(sys.argv[1]), 0
while True:
    ok, frame = capture.read()
    if not ok:
        break
    pose.process(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    frames += 1
print(frames)
"""


def _timed(command: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    started = time.perf_counter()
    result = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    if result.returncode != 0:
        raise RuntimeError(f"{command[:3]} failed: {result.stderr.strip()[-500:]}")
    return wall, result


def _multiview() -> dict:
    from exoadapt.video.calibration import read_calibration
    from exoadapt.video.landmarks import read_people
    from exoadapt.video.multiview import MultiviewSettings, View, reconstruct

    ours, peer, views = [], [], []
    with tempfile.TemporaryDirectory() as folder:
        for camera in CAMERAS:
            video, out = MULTIVIEW / "videos" / f"{camera}.mp4", Path(folder) / f"{camera}.npz"
            estimate = [str(POSE_PYTHON), "-m", "exoadapt.video.estimate", str(video), str(out)]
            ours.append(
                statistics.median(_timed([*estimate, "--people"])[0] for _ in range(REPEATS))
            )
            peer.append(
                statistics.median(
                    _timed([str(POSE_PYTHON), "-c", PEER, str(video)])[0] for _ in range(REPEATS)
                )
            )
            views.append(View(str(out), camera, read_people(out)))
    readings = read_calibration(MULTIVIEW / "calibration" / "Calib.qca.txt")
    # The default chooses each landmark's views over the clip; frame-by-frame view
    # dropping, its predecessor, is timed beside it.
    seconds, per_frame = [], []
    for _ in range(RECONSTRUCT_REPEATS):
        started = time.perf_counter()
        reconstruct(views, readings)
        seconds.append(time.perf_counter() - started)
        started = time.perf_counter()
        reconstruct(views, readings, MultiviewSettings(selection="per_frame"))
        per_frame.append(time.perf_counter() - started)
    frames = sum(view.people.timestamps_s.shape[0] for view in views)
    per_recording = views[0].people.timestamps_s.shape[0]
    return {
        "multiview_frames_per_s": round(frames / sum(ours), 2),
        "multiview_views": len(views),
        "multiview_frames": frames,
        "multiview_estimate_wall_s": [round(value, 3) for value in ours],
        "multiview_peer_frames_per_s": round(frames / sum(peer), 2),
        "multiview_ratio_to_peer": round(sum(ours) / sum(peer), 3),
        "reconstruct_ms_per_frame": round(1000 * statistics.median(seconds) / per_recording, 3),
        "reconstruct_median_of_s": [round(value, 3) for value in seconds],
        "reconstruct_per_frame_selection_ms_per_frame": round(
            1000 * statistics.median(per_frame) / per_recording, 3
        ),
        "reconstruct_ratio_to_per_frame_selection": round(
            statistics.median(seconds) / statistics.median(per_frame), 3
        ),
    }


def run() -> dict:
    if not POSE_PYTHON.exists():
        return {"skipped": f"the pose environment is missing ({POSE_PYTHON})"}
    from exoadapt.video.landmarks import read_landmarks

    ours, peer = [], []
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "landmarks.npz"
        for _ in range(REPEATS):
            wall, _ = _timed(
                [str(POSE_PYTHON), "-m", "exoadapt.video.estimate", str(DEMO), str(out)]
            )
            ours.append(wall)
        landmarks = read_landmarks(out)
    for _ in range(REPEATS):
        wall, result = _timed([str(POSE_PYTHON), "-c", PEER, str(DEMO)])
        peer.append(wall)
    frames = landmarks.frame_count
    assert int(result.stdout.split()[-1]) == frames
    wall, peer_wall = statistics.median(ours), statistics.median(peer)
    return {
        "frames_per_s": round(frames / wall, 2),
        "frames": frames,
        "wall_s": round(wall, 3),
        # benchmarks/run.py overwrites wall_s with the whole benchmark's time; kept here too.
        "estimate_wall_s": round(wall, 3),
        "repeats": REPEATS,
        "median_of": [round(value, 3) for value in ours],
        "pose_calls_per_frame": round(landmarks.meta["estimator"]["pose_calls"] / frames, 2),
        "frames_found": int(landmarks.found.sum()),
        "peer": "mediapipe legacy Pose alone, tracking mode, full frame (one person)",
        "peer_frames_per_s": round(frames / peer_wall, 2),
        "peer_median_of": [round(value, 3) for value in peer],
        "ratio_to_peer": round(wall / peer_wall, 3),
        **_multiview(),
        "cpu_count": os.cpu_count(),
    }


if __name__ == "__main__":
    print(run())
