"""Camera calibrations (exoadapt.video.calibration) and triangulation
(exoadapt.video.triangulation), on the shipped Qualisys calibration of the Pose2Sim
multi-person demo and on points projected through it."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from exoadapt.errors import InputError
from exoadapt.paths import REPO_ROOT
from exoadapt.video.calibration import (
    Camera,
    CameraCalibration,
    read_calibration,
    read_qca,
    write_toml,
)
from exoadapt.video.triangulation import (
    TrackSettings,
    _viterbi,
    choose_reading,
    reprojection_errors,
    triangulate,
    triangulate_track,
    view_subsets,
)

DEMO = REPO_ROOT / "resources" / "video_pose2sim_multiperson"
QCA = DEMO / "calibration" / "Calib.qca.txt"
UPRIGHT = "R world -> camera, y and z flipped"  # QTM's camera axes: y up, z backwards


@pytest.fixture(scope="module")
def readings() -> tuple[CameraCalibration, ...]:
    return read_qca(QCA)


@pytest.fixture(scope="module")
def lab(readings) -> CameraCalibration:
    (reading,) = [r for r in readings if r.interpretation == UPRIGHT]
    return reading


def body_points(count: int = 200, seed: int = 0) -> np.ndarray:
    """Points where a person stands on the lab's force platform: within 0.4 m of the
    origin across, 0 to 1.8 m up."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-0.4, 0.4, count), rng.uniform(-0.4, 0.4, count), rng.uniform(0, 1.8, count)]
    )


def projected(calibration: CameraCalibration, points: np.ndarray) -> np.ndarray:
    return np.stack([camera.project(points) for camera in calibration.cameras])


def test_the_qualisys_export_is_read_in_pixels_and_metres(readings):
    assert len(readings) == 8  # world->camera or back, times four axis conventions
    for reading in readings:
        assert reading.names == ("cam01", "cam02", "cam03", "cam04")
        cam01 = reading.cameras[0]
        assert (cam01.width, cam01.height) == (1088, 1920)
        # Sub-pixel units / 64 (the sensor's 69568 over the image's 1087 pixels).
        assert cam01.matrix[0, 0] == pytest.approx(107599.671875 / 64)
        assert cam01.matrix[1, 2] == pytest.approx(60680.792969 / 64)
        np.testing.assert_allclose(cam01.distortion, [-0.046183, 0.139983, 0.000608, 0.00069, 0])
        # Whatever the rotation means, the camera stands where the file says (mm -> m).
        np.testing.assert_allclose(cam01.centre, [1.4602324, -1.9091590, 1.8965059], atol=1e-6)


def test_the_upright_reading_sees_the_lab_floor_with_up_pointing_up(lab):
    """The lab's origin (the force platform) lies in every image, 3 to 5 m ahead, and a
    point 1.7 m above it projects higher in the image: people stand upright in the videos."""
    for camera in lab.cameras:
        depth = camera.to_camera(np.zeros(3))[2]
        assert 2.5 < depth < 5.0, camera.name
        floor, head = camera.project(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.7]]))
        assert 0 <= floor[0] < camera.width and 0 <= floor[1] < camera.height, camera.name
        assert head[1] < floor[1] - 300, camera.name


def test_points_seen_by_every_camera_come_back_exactly(lab):
    points = body_points()
    result = triangulate(lab, projected(lab, points))
    np.testing.assert_allclose(result.points, points, atol=1e-7)
    assert result.used.all() and np.nanmax(result.errors_px) < 1e-6
    assert result.views.tolist() == [4] * len(points)
    errors = reprojection_errors(lab, points, projected(lab, points))
    np.testing.assert_allclose(errors, 0, atol=1e-6)


def test_a_view_far_off_is_dropped_and_a_point_two_views_disagree_on_is_not_kept(lab):
    points = body_points(50)
    pixels = projected(lab, points)
    rng = np.random.default_rng(1)
    pixels += rng.normal(0, 0.5, pixels.shape)  # detector noise
    pixels[2, :10] += 60.0  # camera 3 sees the first ten points 85 px off
    result = triangulate(lab, pixels, max_error_px=8.0)
    assert not result.used[2, :10].any() and result.used[:, 10:].all()
    assert np.abs(result.points - points).max() < 0.01
    assert result.views[:10].tolist() == [3] * 10
    # Two views only, one of them off: nothing to drop, so no point.
    pair = lab.subset(["cam01", "cam03"])
    alone = triangulate(pair, pixels[[0, 2]], max_error_px=8.0)
    assert np.isnan(alone.points[:10]).all() and not alone.used[:, :10].any()
    assert np.isfinite(alone.points[10:]).all()


def test_unseen_and_zero_weight_views_are_left_out(lab):
    points = body_points(20)
    pixels = projected(lab, points)
    weights = np.ones(pixels.shape[:2])
    pixels[0, :5] = np.nan  # camera 1 did not see these
    weights[1, :5] = 0.0  # camera 2 had no confidence in them
    pixels[1, :5] += 500.0  # (so its pixels there must not count)
    result = triangulate(lab, pixels, weights)
    np.testing.assert_allclose(result.points, points, atol=1e-7)
    assert result.views[:5].tolist() == [2] * 5
    assert np.isnan(result.errors_px[0, :5]).all()
    pixels[2:, :5] = np.nan  # now only the zero-weight view and nothing else
    assert np.isnan(triangulate(lab, pixels, weights).points[:5]).all()


def test_view_subsets_hold_every_combination_of_enough_views_most_first():
    subsets = view_subsets(4, 2)
    assert len(subsets) == 11  # 6 pairs, 4 triples, all four
    assert subsets[0].all() and (np.diff(subsets.sum(axis=1)) <= 0).all()
    assert len({tuple(s) for s in subsets}) == 11
    assert view_subsets(3, 3).tolist() == [[True, True, True]]


def _wrist_path(frames: int) -> np.ndarray:
    """(T, 1, 3) a wrist moving 1.5 cm a frame over the platform."""
    t = np.arange(frames)[:, None]
    return (np.array([0.0, 0.0, 1.2]) + 0.015 * t * np.array([1.0, 0.5, 0.0]))[:, None]


def test_continuity_tells_two_pairs_of_views_that_both_fit_apart(lab):
    """In frames 10-19 cameras 3 and 4 both follow another person's wrist 40 cm away: the
    pairs (1, 2) and (3, 4) each fit exactly, and only the path says which is right."""
    frames = 30
    wrist = _wrist_path(frames)
    other = wrist + np.array([0.4, -0.1, 0.0])
    pixels = np.stack([projected(lab, wrist[t]) for t in range(frames)], axis=1)  # (V, T, 1, 2)
    for view in (2, 3):
        pixels[view, 10:20] = [lab.cameras[view].project(other[t]) for t in range(10, 20)]
    weights = np.ones(pixels.shape[:3])
    weights[2:, 10:20] = 2.0  # the wrong views more confident than the right ones
    costs = TrackSettings(step_scale_m=0.05)
    result = triangulate_track(lab, pixels, weights, 8.0, 2, costs)
    points = result.points.reshape(frames, 3)
    np.testing.assert_allclose(points, wrist[:, 0], atol=1e-6)
    used = result.used.reshape(4, frames)
    assert used[:, :10].all() and used[:, 20:].all()
    assert used[:2, 10:20].all() and not used[2:, 10:20].any()


def test_frames_left_out_do_not_make_a_jump_free():
    """A landmark found at 0 m, lost for a frame, then found both where it was and 1 m away
    by a candidate that costs less: the path stays, because after the lost frame the move
    is still counted from where it was last."""
    frames = 7
    candidates = np.full((2, frames, 1, 3), np.nan)
    candidates[0, :, 0] = 0.0
    candidates[1, 4:, 0] = [1.0, 0.0, 0.0]
    unary = np.full((3, frames, 1), np.inf)
    unary[0] = 1.0
    unary[1, 4:] = 0.5  # more views agree on the wrong point
    unary[:2, 3] = np.inf  # frame 3: nothing fits
    unary[2] = 4.0  # leaving a frame out
    path = _viterbi(candidates, unary, step_scale_m=0.05, jump_cost=16.0)[:, 0]
    assert path.tolist() == [0, 0, 0, 2, 0, 0, 0]
    # Once the wrong point is cheaper for long enough, the path does move (one jump).
    unary[1, 4:] = -5.0
    assert _viterbi(candidates, unary, 0.05, 16.0)[4:, 0].tolist() == [1, 1, 1]


def test_the_reading_is_chosen_by_reprojection(readings, lab):
    points = body_points()
    pixels = projected(lab, points) + np.random.default_rng(2).normal(0, 1.0, (4, 200, 2))
    chosen, checks = choose_reading(readings, pixels)
    assert chosen.interpretation == UPRIGHT
    by_name = {check.interpretation: check for check in checks}
    assert by_name[UPRIGHT].median_error_px < 2.0 and by_name[UPRIGHT].in_front == 1.0
    others = [c for c in checks if c.interpretation != UPRIGHT and c.in_front >= 0.95]
    assert all(c.median_error_px > 20 for c in others)
    shifted = pixels.copy()
    shifted[1] += 150.0  # a calibration of other cameras, or other videos
    with pytest.raises(InputError, match=r"Calib\.qca\.txt: the calibration does not fit"):
        choose_reading(readings, shifted)


def test_a_toml_written_and_read_back_is_the_same_calibration(lab, tmp_path):
    path = tmp_path / "Calib.toml"
    write_toml(lab, path)
    documented, inverse = read_calibration(path)
    assert documented.names == lab.names and "inverted" in inverse.interpretation
    points = body_points(30)
    np.testing.assert_allclose(projected(documented, points), projected(lab, points), atol=1e-6)
    chosen, _ = choose_reading((inverse, documented), projected(lab, points))
    assert chosen is documented


def test_an_opencv_yaml_is_read(lab, tmp_path):
    import cv2

    path = tmp_path / "cameras.yml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.startWriteStruct("names", cv2.FileNode_SEQ)
    for camera in lab.cameras:
        storage.write("", camera.name)
    storage.endWriteStruct()
    for index, camera in enumerate(lab.cameras):
        storage.write(f"K_{camera.name}", camera.matrix)
        storage.write(f"dist_{camera.name}", camera.distortion.reshape(1, 5))
        if index % 2:
            storage.write(f"Rot_{camera.name}", camera.rotation)
        else:
            storage.write(f"R_{camera.name}", cv2.Rodrigues(camera.rotation)[0])
        storage.write(f"T_{camera.name}", camera.translation.reshape(3, 1))
        storage.write(f"size_{camera.name}", np.array([[camera.width, camera.height]], float))
    storage.release()
    documented, _ = read_calibration(path)
    points = body_points(30)
    np.testing.assert_allclose(projected(documented, points), projected(lab, points), atol=1e-6)


def _qca_with(tmp_path: Path, old: str, new: str) -> Path:
    text = QCA.read_text()
    assert old in text
    path = tmp_path / "Calib.qca.txt"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('sensorMaxV="122816"', 'sensorMaxV="100000"', r"camera cam01: sub-pixel scale 64 in u"),
        ('r11="0.5536380477336265"', 'r11="2.5"', r"camera cam01: .*not a proper rotation"),
        ('focalLengthU="107599.671875"', 'focalLengthU="big"', r"camera cam01: intrinsic focalL"),
        ("<transform ", "<other ", r"camera cam01: no <transform>"),
    ],
)
def test_a_bad_qualisys_camera_is_named(tmp_path, old, new, message):
    with pytest.raises(InputError, match=message) as error:
        read_calibration(_qca_with(tmp_path, old, new))
    assert "Calib.qca.txt" in str(error.value)


def test_other_bad_calibrations_are_named(tmp_path, lab):
    broken = tmp_path / "broken.qca.txt"
    broken.write_text("<calibration><cameras>")
    with pytest.raises(InputError, match=r"broken\.qca\.txt: not readable XML"):
        read_calibration(broken)
    with pytest.raises(InputError, match=r"no such calibration file"):
        read_calibration(tmp_path / "absent.toml")
    other = tmp_path / "calibration.json"
    other.write_text("{}")
    with pytest.raises(InputError, match=r"not a calibration this reads"):
        read_calibration(other)
    toml = tmp_path / "Calib.toml"
    write_toml(lab, toml)
    toml.write_text(toml.read_text().replace("fisheye = false", "fisheye = true", 1))
    with pytest.raises(InputError, match=r"Calib\.toml: cam01: a fisheye camera"):
        read_calibration(toml)
    write_toml(lab, toml)
    toml.write_text(toml.read_text().replace("size = [1088, 1920]", "size = [1088]", 1))
    with pytest.raises(InputError, match=r"camera cam01: size has shape \(1,\)"):
        read_calibration(toml)
    with pytest.raises(InputError, match=r"no camera \['cam09'\]"):
        lab.subset(["cam01", "cam09"])
    with pytest.raises(InputError, match="cameras named twice"):
        replace(lab, cameras=(lab.cameras[0], lab.cameras[0]))
    with pytest.raises(ValueError, match="camera x: rotation has shape"):
        Camera("x", 10, 10, np.eye(3), np.zeros(5), np.eye(2), np.zeros(3))
