"""Every person of each view (``estimate --people``) and their reconstruction across the
calibrated views of the Pose2Sim multi-person demo (exoadapt.video.multiview).

The four videos are estimated once per test session (about a minute on two cores)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import run_estimator
from exoadapt.errors import InputError
from exoadapt.motion.clip import ClipMeta
from exoadapt.paths import REPO_ROOT
from exoadapt.video.calibration import read_calibration
from exoadapt.video.landmarks import read_people
from exoadapt.video.multiview import (
    MIRRORED,
    MultiviewSettings,
    View,
    check_views,
    reconstruct,
)
from exoadapt.video.multiview_clip import (
    BONES,
    NEEDED_LANDMARKS,
    TemporalSettings,
    bridge_landmarks,
    drop_outliers,
    multiview_to_clip,
    up_rotation,
)
from exoadapt.video.multiview_run import (
    MultiviewInputs,
    aligned_views,
    checked_flexion,
    choose_person,
    depth_share,
    elbow_flexion_deg,
    run_multiview,
    run_quicklook,
)
from exoadapt.video.sources import multiview_sources
from exoadapt.video.to_smpl import VideoSettings

DEMO = REPO_ROOT / "resources" / "video_pose2sim_multiperson"
CAMERAS = ("cam01", "cam02", "cam03", "cam04")
QCA = DEMO / "calibration" / "Calib.qca.txt"


@pytest.fixture(scope="session")
def demo_people_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("multiview")
    files = {}
    for camera in CAMERAS:
        out = folder / f"{camera}.npz"
        result = run_estimator(DEMO / "videos" / f"{camera}.mp4", out, "--people")
        assert result.returncode == 0, result.stderr[-2000:]
        files[camera] = out
    return files


@pytest.fixture(scope="session")
def demo_people(demo_people_files) -> dict[str, object]:
    return {camera: read_people(path) for camera, path in demo_people_files.items()}


@pytest.fixture(scope="session")
def demo_inputs(demo_people_files) -> MultiviewInputs:
    return MultiviewInputs(
        people=tuple(demo_people_files[c] for c in CAMERAS),
        cameras=CAMERAS,
        calibration=QCA,
        videos=tuple(DEMO / "videos" / f"{c}.mp4" for c in CAMERAS),
    )


@pytest.fixture(scope="session")
def demo_views(demo_people) -> list[View]:
    return [View(f"{camera}.npz", camera, demo_people[camera]) for camera in CAMERAS]


@pytest.fixture(scope="session")
def demo(demo_views):
    return reconstruct(demo_views, read_calibration(QCA))


def test_every_person_of_a_view_is_kept(demo_people):
    for camera, people in demo_people.items():
        assert people.people >= 2, camera  # the man and the woman, in every view
        found = (people.source_pass != 0).sum(axis=1)
        assert sorted(found)[-2] >= 60, (camera, found)
        assert people.timestamps_s.shape == (100,) and people.meta["video"]["fps"] == 60.0
        one = people.person(0)
        assert one.meta["chosen_track_id"] == int(people.track_ids[0])


def test_both_people_are_found_in_every_view_under_the_upright_reading(demo):
    assert demo.calibration.interpretation == "R world -> camera, y and z flipped"
    assert len(demo.people) == 2
    for person in demo.people:
        assert all(len(tracks) == 1 for tracks in person.tracks), person.tracks
    # No track is both people's.
    first, second = (person.tracks for person in demo.people)
    assert all(a != b for a, b in zip(first, second, strict=True))
    # Shoulders and hips triangulated (two views or more within the view-dropping bound)
    # in most frames: the woman in all 100, the man, who balances with his arms out and is
    # hidden behind her in one view, in 79 when this was written.
    woman, man = demo.people
    for person, share in ((woman, 0.95), (man, 0.75)):
        body = person.points[:, [11, 12, 23, 24]]
        assert np.isfinite(body).all(axis=(1, 2)).mean() >= share


def test_the_triangulated_points_reproject_onto_the_keypoints(demo):
    """Median and 95th percentile of the reprojection error over every body landmark and
    view used: 5.6 and 12.8 px for both people when this was written (2026-12-21), on
    1088 x 1920 images where the people stand 700 to 1400 px tall."""
    for person in demo.people:
        errors = person.used_errors()
        assert np.median(errors) < 8.0
        assert np.percentile(errors, 95) < 15.0  # the view-dropping bound
        assert (person.views_used[person.views_used > 0] >= 2).all()
    other = {check.interpretation: check for check in demo.reading_checks}
    best = other[demo.calibration.interpretation].median_error_px
    assert all(
        c.median_error_px > best for n, c in other.items() if n != demo.calibration.interpretation
    )


def test_left_and_right_mirror_into_each_other():
    assert MIRRORED[11] == 12 and MIRRORED[12] == 11 and MIRRORED[0] == 0
    assert sorted(MIRRORED) == list(range(33))
    assert [MIRRORED[j] for j in MIRRORED] == list(range(33))


def test_views_that_do_not_line_up_are_refused(demo_views):
    readings = read_calibration(QCA)
    shorter = replace(
        demo_views[1],
        people=replace(
            demo_views[1].people,
            timestamps_s=demo_views[1].people.timestamps_s[:90],
            world=demo_views[1].people.world[:, :90],
            image=demo_views[1].people.image[:, :90],
            visibility=demo_views[1].people.visibility[:, :90],
            box=demo_views[1].people.box[:, :90],
            source_pass=demo_views[1].people.source_pass[:, :90],
        ),
    )
    with pytest.raises(InputError, match=r"cam02\.npz: 90 frames, cam01\.npz has 100"):
        check_views([demo_views[0], shorter], readings[0])
    with pytest.raises(InputError, match=r"Calib\.qca\.txt: no camera \['cam07'\]"):
        reconstruct([demo_views[0], replace(demo_views[1], camera="cam07")], readings)
    with pytest.raises(InputError, match="at least 2 views"):
        check_views(demo_views[:1], readings[0])


def test_videos_given_to_the_wrong_cameras_do_not_fit_the_calibration(demo_views):
    swapped = [replace(view, camera=camera) for view, camera in
               zip(demo_views, ("cam02", "cam01", "cam03", "cam04"), strict=True)]  # fmt: skip
    with pytest.raises(InputError, match=r"Calib\.qca\.txt: the calibration does not fit"):
        reconstruct(swapped, read_calibration(QCA))


def test_a_strict_association_leaves_nobody_to_reconstruct(demo_views):
    strict = MultiviewSettings(max_epipolar_fraction=1e-6)
    with pytest.raises(InputError, match="no person is seen in 2 of the views"):
        reconstruct(demo_views, read_calibration(QCA), strict)


def test_more_views_than_the_clip_wide_search_takes_are_named(demo_views):
    """Nine views (the demo's four, some twice under other names): every subset of them
    would be a candidate, so choosing views over the clip refuses and says what to set."""
    readings = []
    for reading in read_calibration(QCA):
        copies = [replace(camera, name=f"{camera.name}_{k}") for k in range(3)
                  for camera in reading.cameras][:9]  # fmt: skip
        readings.append(replace(reading, cameras=tuple(copies)))
    views = [replace(demo_views[i % 4], camera=camera.name)
             for i, camera in enumerate(readings[0].cameras)]  # fmt: skip
    with pytest.raises(InputError, match=r"9 views.*selection: per_frame"):
        reconstruct(views, readings)


# --------------------------------------------------------------------------- to a clip


def test_a_spike_in_time_is_an_outlier_and_a_slow_drift_is_not():
    t = np.arange(60) / 60.0
    points = np.zeros((60, 2, 3))
    points[:, 0, 0] = 0.5 * t  # walking slowly
    points[:, 1, 2] = 1.0 + 0.05 * np.sin(2 * np.pi * t)
    points[30, 1] += [0.0, 0.2, 0.0]  # one wrong two-view point, 20 cm off
    points[10, 0] = np.nan
    outliers = drop_outliers(points, 7, TemporalSettings())
    assert outliers.sum() == 1 and outliers[30, 1]


def test_short_gaps_are_bridged_and_long_ones_kept():
    points = np.tile(np.arange(20.0)[:, None, None], (1, 1, 3))
    confidence = np.ones((20, 1))
    points[3:5] = np.nan  # 2 frames
    points[8:16] = np.nan  # 8 frames
    bridged, weight = bridge_landmarks(points, confidence, max_gap=3)
    np.testing.assert_allclose(bridged[3:5, 0, 0], [3.0, 4.0])
    assert np.isnan(bridged[8:16]).all() and weight[3, 0] == 0.5


def test_up_is_the_world_axis_along_the_body(demo):
    woman = demo.people[0]
    found = np.isfinite(woman.points[:, NEEDED_LANDMARKS]).all(axis=(1, 2))
    rotation = up_rotation(woman.points, found, "demo")
    np.testing.assert_allclose(rotation[1], [0, 0, 1])  # QTM's world: z up
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    lying = woman.points[:, :, [1, 2, 0]]  # the same person in a world with y along the body
    np.testing.assert_allclose(up_rotation(lying, found, "demo")[1], [0, 1, 0])
    with pytest.raises(InputError, match="demo: no upright person"):
        up_rotation(np.zeros_like(woman.points), found, "demo")


def test_each_person_becomes_a_clip_with_its_bone_lengths_checked(demo):
    for k, person in enumerate(demo.people):
        clip = multiview_to_clip(
            person,
            demo.fps,
            VideoSettings(),
            TemporalSettings(),
            source="demo",
            meta=ClipMeta("multiview", f"P{k}", task=None),
        )
        assert clip.meta.source_format == "multiview" and clip.frame_count == 100
        found = clip.confidence.max(axis=1) > 0
        assert found.mean() >= 0.8 and np.isfinite(clip.joints[found]).all()
        assert set(clip.meta.extra["bone_length_cv"]) == set(BONES)
        # Standing on the floor of the calibrated world: pelvis about a metre above it.
        assert 0.6 < np.nanmedian(clip.joints[found, 0, 1]) < 1.2
    woman = multiview_to_clip(
        demo.people[0], demo.fps, VideoSettings(), TemporalSettings(),
        source="demo", meta=ClipMeta("multiview", "P0"),
    )  # fmt: skip
    # She stands still: her legs keep their lengths within 6 % when written.
    legs = {
        k: v for k, v in woman.meta.extra["bone_length_cv"].items() if "thigh" in k or "shank" in k
    }
    assert max(legs.values()) < 0.06, legs


def test_views_chosen_over_the_clip_keep_the_mans_arm_bones(demo_views):
    """The man's arms, seen by two views that agree in much of the clip, one of which
    drifts onto the woman in some frames: views chosen over the clip keep his upper arms
    and forearms within 8 % (2.9 to 7.6 % when written); frame by frame, the wrong pair
    of views stretches his right upper arm by 27 %."""
    readings = read_calibration(QCA)

    def worst_arm_bone(selection: str) -> float:
        demo = reconstruct(demo_views, readings, MultiviewSettings(selection=selection))
        man = multiview_to_clip(
            demo.people[1], demo.fps, VideoSettings(), TemporalSettings(),
            source="demo", meta=ClipMeta("multiview", "man"),
        )  # fmt: skip
        variation = man.meta.extra["bone_length_cv"]
        return max(v for bone, v in variation.items() if "arm" in bone)

    assert worst_arm_bone("in_time") < 0.08
    assert worst_arm_bone("per_frame") > 0.15


# --------------------------------------------------------------------------- config and rule

ENTRY = {
    "clip": "demo",
    "videos": [f"resources/video_pose2sim_multiperson/videos/{c}.mp4" for c in CAMERAS],
    "calibration": "resources/video_pose2sim_multiperson/calibration/Calib.qca.txt",
    "cameras": list(CAMERAS),
    "performer": "man",
}


def test_a_multiview_entry_is_read_and_checked():
    (source,) = multiview_sources([ENTRY], REPO_ROOT, ["wave"], "config.yaml")
    assert source.output == "results/motion/multiview/demo.npz"
    assert source.video("cam03").name == "cam03.mp4" and source.follow == "most_seen"
    assert source.people_file("cam02") == "results/video/multiview/demo/cam02.people.npz"
    bad = [
        ({"cameras": list(CAMERAS[:3])}, r"multiview\[0\]\.cameras: 4 videos but 3 cameras"),
        ({"cameras": ["cam01"] * 4}, "a camera named twice"),
        ({"videos": ENTRY["videos"][:1], "cameras": ["cam01"]}, "needs at least 2 videos"),
        ({"task": "juggling"}, r"\.task: unknown task 'juggling'"),
        ({"follow": {"rule": "tallest"}}, r"\.follow: rule 'tallest'"),
        ({"offsets_frames": [0, 1]}, r"\.offsets_frames: needs one frame count"),
    ]
    for change, message in bad:
        with pytest.raises(InputError, match=message):
            multiview_sources([{**ENTRY, **change}], REPO_ROOT, ["wave"], "config.yaml")
    with pytest.raises(InputError, match="clip 'demo' listed twice"):
        multiview_sources([ENTRY], REPO_ROOT, ["wave"], "config.yaml", taken=["demo"])


def test_offsets_line_the_views_up(demo_views):
    moved = aligned_views(demo_views, [0, 3, 0, 1])
    assert [v.people.timestamps_s.shape[0] for v in moved] == [97] * 4
    np.testing.assert_array_equal(moved[1].people.image, demo_views[1].people.image[:, 3:100])
    assert moved[3].people.timestamps_s[0] == 0.0
    assert aligned_views(demo_views, None) == list(demo_views)
    with pytest.raises(InputError, match="leave fewer than 2 frames"):
        aligned_views(demo_views, [99, 0, 0, 0])


def test_the_person_followed_is_the_one_asked_for(demo):
    assert choose_person(demo, "most_seen") == 0
    # The man balances on the platform 1 m along -x; the woman stands by the origin.
    assert choose_person(demo, "central", (-1.0, 0.0, 0.9)) == 1
    assert choose_person(demo, "central") == 0


@pytest.mark.workflow
def test_the_multiview_target_estimates_every_view_once(tmp_path):
    from exoadapt.workflow_api import dry_run

    jobs = dry_run(["multiview"], workdir=tmp_path)
    people = sorted(job.outputs[0] for job in jobs if job.rule == "multiview_people")
    assert people == [
        f"results/video/multiview/pose2sim_balance/{camera}.people.npz" for camera in CAMERAS
    ]
    (smpl,) = [job for job in jobs if job.rule == "multiview_to_smpl"]
    assert set(people) <= set(smpl.inputs)
    assert "results/motion/multiview/pose2sim_balance.npz" in smpl.outputs


def test_the_rule_writes_the_mans_clip_and_a_report_of_the_views_agreement(demo_inputs, tmp_path):
    files = demo_inputs
    clip_out, report_out = tmp_path / "man.npz", tmp_path / "reconstruction.json"
    clip = run_multiview(
        files,
        clip_out,
        report_out,
        performer="man",
        task=None,
        follow="central",
        follow_point=(-1.0, 0.0, 0.9),
        offsets=None,
        settings=MultiviewSettings(),
        temporal=TemporalSettings(),
        video_settings=VideoSettings(),
    )
    assert clip_out.exists() and clip.meta.extra["person"] == 1
    report = json.loads(report_out.read_text())
    assert report["kept_person"] == 1 and len(report["people"]) == 2
    assert [r["without"] for r in report["leave_one_camera_out"]] == list(CAMERAS)
    for record in report["leave_one_camera_out"]:
        assert "error" in record or record["left_elbow_rms_deg"] >= 0
    assert [r["camera"] for r in report["monocular_against_views"]] == list(CAMERAS)
    for every, checked in zip(
        report["monocular_against_views"], report["monocular_against_checked_views"], strict=True
    ):
        for arm in ("left", "right"):  # a subset of the frames
            assert 0 < checked[f"{arm}_frames"] < every[f"{arm}_frames"]
    flags = report["depth_share_against_error"]
    assert [r["camera"] for r in flags] == list(CAMERAS)
    for record in flags:
        for arm in ("left", "right"):
            assert record[f"{arm}_frames"] >= 10 and -1 <= record[f"{arm}_spearman"] <= 1


def test_the_depth_share_is_one_along_the_cameras_axis_and_zero_across():
    world = np.zeros((2, 33, 3))
    world[:, 13] = [0.0, 0.3, 0.0]  # left elbow below the shoulder, across the axis
    world[0, 15] = [0.0, 0.3, 0.25]  # frame 0: the forearm points away from the camera
    world[1, 15] = [0.25, 0.3, 0.0]  # frame 1: across
    world[:, 14], world[:, 16] = [0.0, 0.3, 0.0], [0.0, 0.55, 0.0]
    share = depth_share(world)
    np.testing.assert_allclose(share["left"], [1.0, 0.0])
    np.testing.assert_allclose(share["right"], [0.0, 0.0])


def test_a_flexion_is_checked_only_where_three_views_agree_on_the_whole_arm():
    flexion = {"left": np.array([10.0, 20.0, 30.0]), "right": np.array([1.0, 2.0, 3.0])}
    used = np.zeros((4, 3, 33), dtype=bool)
    used[:3, :, [11, 13, 15]] = True  # the left arm: three views in every frame
    used[2, 1, 13] = False  # but only two for its elbow in frame 1
    used[:, :, [12, 14, 16]] = True
    used[1:, 2, 16] = False  # the right wrist: one view in frame 2
    checked = checked_flexion(flexion, used)
    np.testing.assert_array_equal(checked["left"], [10.0, np.nan, 30.0])
    np.testing.assert_array_equal(checked["right"], [1.0, 2.0, np.nan])


def test_elbow_flexion_is_zero_straight_and_ninety_at_a_right_angle():
    points = np.zeros((2, 33, 3))
    points[:, 11] = [0.0, 0.0, 0.3]  # left shoulder above the elbow
    points[0, 15] = [0.0, 0.0, -0.25]  # straight down
    points[1, 15] = [0.25, 0.0, 0.0]  # forward
    np.testing.assert_allclose(elbow_flexion_deg(points)["left"], [0.0, 90.0], atol=1e-9)
    assert np.isnan(elbow_flexion_deg(points)["right"]).all()  # no right arm


@pytest.mark.workflow
@pytest.mark.parametrize(
    ("change", "phrase", "named"),
    [
        # Videos given to the wrong cameras: the geometry does not fit them.
        ({"cameras": ["cam02", "cam01", "cam03", "cam04"]}, "calibration does not fit", "Calib"),
        # A camera the calibration does not have.
        ({"cameras": ["cam01", "cam02", "cam03", "cam09"]}, "no camera ['cam09']", "Calib"),
        # Offsets that leave the views nothing to share: the first view's file.
        ({"offsets_frames": [99, 0, 0, 0]}, "leave fewer than 2 frames", "cam01.people.npz"),
    ],
)
def test_the_rule_fails_on_one_line_naming_the_file_and_writes_nothing(
    demo_people_files, tmp_path, change, phrase, named
):
    import shutil

    from exoadapt.workflow_api import run

    entry = {**ENTRY, "clip": "bad", **change}
    folder = tmp_path / "results" / "video" / "multiview" / "bad"
    folder.mkdir(parents=True)
    for given, camera in zip(CAMERAS, entry["cameras"], strict=True):
        shutil.copy(demo_people_files[given], folder / f"{camera}.people.npz")
    with pytest.raises(Exception):  # noqa: B017 (Snakemake's own exception types vary)
        run(
            ["results/motion/multiview/bad.npz"],
            cores=1,
            config={"video": {"multiview": [entry]}},
            workdir=tmp_path,
            allowed_rules=["multiview_to_smpl"],
        )
    log = (tmp_path / "results/logs/video/multiview/bad/to_smpl.log").read_text()
    last = log.strip().splitlines()[-1]
    assert "FAILED" in last and phrase in last and named in last, last
    assert not (tmp_path / "results/motion/multiview/bad.npz").exists()
    assert not (folder / "reconstruction.json").exists()


def test_the_quick_look_draws_every_view_and_both_elbows(demo_inputs, tmp_path):
    from PIL import Image

    files = demo_inputs
    sheet, elbow = tmp_path / "sheet.png", tmp_path / "elbow.png"
    run_quicklook(
        files,
        follow="central",
        follow_point=(-1.0, 0.0, 0.9),
        offsets=None,
        settings=MultiviewSettings(),
        sheet=sheet,
        elbow=elbow,
    )
    with Image.open(sheet) as image:
        # 4 frames (rows) of 4 portrait views (columns) of 360 px height each
        assert image.size[1] == 4 * 360 and image.size[0] == 4 * round(1088 * 360 / 1920)
    assert elbow.stat().st_size > 10_000
