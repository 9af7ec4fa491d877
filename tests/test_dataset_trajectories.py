"""Elbow trajectories from retargeted tables: one per arm used, bad ones dropped with a reason."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from exoadapt.dataset.contract import TRAJECTORY_COLUMNS
from exoadapt.dataset.settings import DatasetSettings, shortest_splittable
from exoadapt.dataset.trajectories import (
    DROP_REASONS,
    ClipRecording,
    causal_velocity,
    collect_trajectories,
)
from exoadapt.errors import InputError
from exoadapt.motion.clip import ClipMeta
from exoadapt.retarget.contract import TABLE_COLUMNS

SETTINGS = DatasetSettings(rate_hz=100.0)


def elbow_table(samples: int, rate_hz: float = 100.0, phase: float = 0.0) -> pd.DataFrame:
    """A retargeted table as read_elbow_table returns it: slow curls on both arms (with
    the retargeting's centred velocity, which the dataset does not read)."""
    t = np.arange(samples) / rate_hz
    q = 1.0 + 0.6 * np.sin(2 * np.pi * 0.5 * t + phase)
    dq = 0.6 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t + phase)
    table = pd.DataFrame(
        {
            "t": t,
            "elbow_right_rad": q,
            "elbow_right_velocity_rad_s": dq,
            "elbow_left_rad": q[::-1].copy(),
            "elbow_left_velocity_rad_s": -dq[::-1],
            "fit_error_mm": 1.0,
        }
    )
    return table[list(TABLE_COLUMNS)]


def recording(clip, task, performer="P01", arms=None, table=None, source="synthetic"):
    extra = {} if arms is None else {"arms_performed": list(arms)}
    meta = ClipMeta(
        source_format="synthetic" if source == "synthetic" else "bvh",
        performer=performer,
        task=task,
        synthetic=source == "synthetic",
        extra=extra,
    )
    return ClipRecording(source, clip, meta, elbow_table(300) if table is None else table)


def test_one_trajectory_per_arm_the_performer_used(catalogue):
    recordings = [
        recording("P04-ok_gesture-00", "ok_gesture", "P04", arms=["left"]),  # a left-hander
        recording(
            "P01-lift_water_bucket_20kg-00", "lift_water_bucket_20kg", arms=["right", "left"]
        ),
        recording("take1", "ok_gesture", "someone", source="cmu_bvh"),  # real: the task's arms
    ]
    result = collect_trajectories(recordings, catalogue.tasks, SETTINGS)
    assert sorted(result.frame["trajectory"].unique()) == [
        "cmu_bvh/take1/right",
        "synthetic/P01-lift_water_bucket_20kg-00/left",
        "synthetic/P01-lift_water_bucket_20kg-00/right",
        "synthetic/P04-ok_gesture-00/left",
    ]
    assert result.dropped == ()
    left = result.frame[result.frame["trajectory"] == "synthetic/P04-ok_gesture-00/left"]
    table = recordings[0].table
    # The first row has no past: the trajectory starts at the second, k from 0 there.
    assert len(left) == len(table) - 1
    np.testing.assert_array_equal(left["q"], table["elbow_left_rad"].iloc[1:])
    np.testing.assert_array_equal(left["t"], table["t"].iloc[1:])
    np.testing.assert_array_equal(left["k"], np.arange(len(table) - 1))
    assert set(left["category"]) == {"gesture"} and set(left["clip"]) == {
        "synthetic/P04-ok_gesture-00"
    }


def test_dq_is_the_backward_difference_of_the_angle(catalogue):
    table = elbow_table(300)
    table["elbow_right_velocity_rad_s"] = 1e6  # the retargeted velocity is not read
    frame = collect_trajectories(
        [recording("curl", "ok_gesture", arms=["right"], table=table)], catalogue.tasks, SETTINGS
    ).frame
    q = table["elbow_right_rad"].to_numpy()
    np.testing.assert_array_equal(frame["dq"], (q[1:] - q[:-1]) * 100.0)
    np.testing.assert_array_equal(frame["dq"], causal_velocity(q, 100.0))
    assert frame["k"].tolist() == list(range(299)) and frame["t"].iloc[0] == table["t"].iloc[1]
    # Close to the true derivative, half a sample late: it lags rather than leads.
    t = frame["t"].to_numpy() - 0.005
    truth = 0.6 * np.pi * np.cos(np.pi * t)
    np.testing.assert_allclose(frame["dq"], truth, atol=2e-4)


def test_dq_never_reads_a_later_sample(catalogue):
    table = elbow_table(300)
    later = table.copy()
    later.loc[200:, "elbow_right_rad"] += 0.05  # only the future from row 200 changes
    frames = [
        collect_trajectories(
            [recording("curl", "ok_gesture", arms=["right"], table=t)], catalogue.tasks, SETTINGS
        ).frame
        for t in (table, later)
    ]
    # Row 200 is k = 199: every earlier k keeps its q and dq, k = 199 sees the step.
    for column in ("q", "dq"):
        np.testing.assert_array_equal(frames[0][column][:199], frames[1][column][:199])
    assert frames[1]["dq"][199] == pytest.approx(frames[0]["dq"][199] + 5.0)
    # A centred derivative, as the retargeting's, would have seen the step a sample early.
    centred = [np.gradient(t["elbow_right_rad"].to_numpy(), 0.01)[199] for t in (table, later)]
    assert centred[0] != centred[1]


def test_the_long_table_follows_the_contract(catalogue):
    recordings = [recording(f"P0{i}-wave_hello-00", "wave_hello", f"P0{i}") for i in (3, 1, 2)]
    frame = collect_trajectories(recordings, catalogue.tasks, SETTINGS).frame
    assert list(frame.columns) == list(TRAJECTORY_COLUMNS)
    assert {c: str(frame[c].dtype) for c in frame} == {
        c: "string" if kind == "string" else kind for c, kind in TRAJECTORY_COLUMNS.items()
    }
    assert frame.equals(frame.sort_values(["trajectory", "k"], ignore_index=True))


def test_bad_trajectories_are_dropped_with_their_reason(catalogue):
    with_nan = elbow_table(300)
    with_nan.loc[150, "elbow_right_rad"] = np.nan  # an interior unsolved frame
    fast = elbow_table(300)
    fast.loc[40, "elbow_right_rad"] = fast.loc[39, "elbow_right_rad"] + 0.25  # 25 rad/s jump
    nan_first = elbow_table(300)
    nan_first.loc[0, "elbow_right_rad"] = np.nan  # the row only the first dq reads
    recordings = [
        recording("nan", "ok_gesture", arms=["right"], table=with_nan),
        recording("nan_first", "ok_gesture", arms=["right"], table=nan_first),
        # 100 rows are 99 samples: the first row is left out.
        recording("short", "ok_gesture", arms=["right"], table=elbow_table(100)),
        recording("fast", "ok_gesture", arms=["right"], table=fast),
        recording("unlabelled", None, source="cmu_bvh"),
        recording("unknown", "juggling", source="cmu_bvh"),
        recording("good", "ok_gesture", arms=["right"]),
    ]
    result = collect_trajectories(recordings, catalogue.tasks, SETTINGS)
    reasons = {d.trajectory: (d.reason, d.detail) for d in result.dropped}
    assert reasons == {
        # A NaN angle is reported as such, at its own time, not as its differences.
        "synthetic/nan/right": ("nan", "1 of 300 samples not finite, the first at t=1.50 s"),
        "synthetic/nan_first/right": (
            "nan",
            "1 of 300 samples not finite, the first at t=0.00 s",
        ),
        "synthetic/short/right": (
            "too_short",
            "99 samples (0.99 s), fewer than min_samples 100",
        ),
        "synthetic/fast/right": (
            "implausible_velocity",
            "|dq| 25.00 rad/s at t=0.40 s exceeds max_velocity_rad_s 20",
        ),
        "cmu_bvh/unlabelled/right": ("no_task_label", "the clip has no task"),
        "cmu_bvh/unlabelled/left": ("no_task_label", "the clip has no task"),
        "cmu_bvh/unknown/right": ("no_task_label", "task 'juggling' is not in the catalogue"),
        "cmu_bvh/unknown/left": ("no_task_label", "task 'juggling' is not in the catalogue"),
    }
    assert {d.reason for d in result.dropped} == set(DROP_REASONS)
    assert list(result.frame["trajectory"].unique()) == ["synthetic/good/right"]
    assert [d.trajectory for d in result.dropped] == sorted(reasons)


def test_a_table_off_the_dataset_rate_is_refused(catalogue):
    off_rate = recording("slow", "ok_gesture", arms=["right"], table=elbow_table(300, 50.0))
    with pytest.raises(InputError, match=r"retarget\.rate_hz"):
        collect_trajectories([off_rate], catalogue.tasks, SETTINGS)


def test_unknown_arms_are_refused(catalogue):
    bad = recording("odd", "ok_gesture", arms=["middle"])
    with pytest.raises(InputError, match="arms_performed"):
        collect_trajectories([bad], catalogue.tasks, SETTINGS)


def test_min_samples_must_leave_room_for_a_split_in_time():
    # 21 samples a side (window 20 + horizon 1) and a gap of 21: 83 = 41 + 21 + 21.
    assert shortest_splittable(0.5, 21, 21) == 83
    assert DatasetSettings(rate_hz=100.0, min_samples=83).gap_samples == 21
    with pytest.raises(ValueError, match=r"dataset\.min_samples is 82"):
        DatasetSettings(rate_hz=100.0, min_samples=82)
    with pytest.raises(ValueError, match="at least 819"):
        DatasetSettings(rate_hz=100.0, window=200, horizon=5, min_samples=100)
