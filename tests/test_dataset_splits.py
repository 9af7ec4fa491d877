"""Partitions and support/query splits: disjoint by performer and clip in meta-training,
disjoint in time with a gap in evaluation, and nothing of evaluation in meta-training."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from exoadapt.dataset.build import assemble
from exoadapt.dataset.settings import DatasetSettings
from exoadapt.dataset.splits import (
    assign_splits,
    placement,
    planned_shards,
    support_performers,
    trajectory_index,
)
from exoadapt.dataset.trajectories import ClipRecording, collect_trajectories
from exoadapt.motion.clip import ClipMeta
from exoadapt.motion.library import clip_name
from exoadapt.motion.synthetic import performing_sides
from exoadapt.retarget.contract import TABLE_COLUMNS

SETTINGS = DatasetSettings(rate_hz=100.0)
SEED = 20250
# Meta-training: one-arm and two-arm; evaluation: one-arm and two-arm.
TASKS = ("wave_hello", "clap_hands", "ok_gesture", "lift_water_bucket_20kg")


def curls(samples: int, phase: float) -> pd.DataFrame:
    t = np.arange(samples) / 100.0
    q = 1.0 + 0.5 * np.sin(np.pi * t + phase)
    dq = 0.5 * np.pi * np.cos(np.pi * t + phase)
    columns = {"t": t, "fit_error_mm": np.ones(samples)}
    for side in ("right", "left"):
        columns[f"elbow_{side}_rad"] = q
        columns[f"elbow_{side}_velocity_rad_s"] = dq
    return pd.DataFrame(columns)[list(TABLE_COLUMNS)]


def library(catalogue, tasks=TASKS, people=None, takes=1):
    """Clips as the synthetic library names them; every person does every task."""
    people = people or catalogue.cohort.ids
    recordings = []
    for number, person in enumerate(people):
        for task in tasks:
            for take in range(takes):
                arms = performing_sides(catalogue.tasks[task], catalogue.cohort[person])
                meta = ClipMeta(
                    "synthetic",
                    person,
                    task,
                    synthetic=True,
                    extra={"arms_performed": list(arms), "take": take},
                )
                table = curls(150 + 13 * number + 7 * take, phase=0.1 * number)
                recordings.append(
                    ClipRecording("synthetic", clip_name(person, task, take), meta, table)
                )
    return recordings


@pytest.fixture(scope="module")
def shards(catalogue):
    dataset = assemble(library(catalogue), catalogue, SETTINGS, SEED)
    return dataset, dataset.shards()


def test_placement_by_task_and_person(catalogue):
    cohort, tasks = catalogue.cohort, catalogue.tasks
    assert placement(tasks["wave_hello"], "P01", cohort).partition == "meta_train"
    assert placement(tasks["wave_hello"], "S01", cohort).protocol == "seen_task_unseen_user"
    assert placement(tasks["ok_gesture"], "P01", cohort).protocol == "unseen_task_seen_user"
    assert placement(tasks["ok_gesture"], "S01", cohort).protocol == "unseen_task_unseen_user"
    # Someone outside the cohort (a real recording) is not an evaluation subject.
    assert placement(tasks["wave_hello"], "cmu131", cohort).partition == "meta_train"


def test_evaluation_tasks_and_subjects_never_reach_meta_training(catalogue, shards):
    dataset, frames = shards
    subjects = {p.id for p in catalogue.cohort.evaluation_subjects}
    evaluation_tasks = {t.id for t in catalogue.tasks.evaluation_tasks}
    meta = pd.concat([f for (partition, _), f in frames.items() if partition == "meta_train"])
    assert len(meta) > 0
    assert not set(meta["performer"]) & subjects
    assert not set(meta["task"]) & evaluation_tasks
    assert set(meta["protocol"]) == {"meta_train"}
    assert sorted(frames) == [
        ("evaluation", "clap_hands"),
        ("evaluation", "lift_water_bucket_20kg"),
        ("evaluation", "ok_gesture"),
        ("evaluation", "wave_hello"),
        ("meta_train", "clap_hands"),
        ("meta_train", "wave_hello"),
    ]
    evaluation = frames[("evaluation", "wave_hello")]
    assert set(evaluation["performer"]) == subjects  # the seen task, unseen users
    # Every kept trajectory is in exactly one shard.
    placed = pd.concat(frames.values())["trajectory"]
    assert set(placed) == set(dataset.trajectories.frame["trajectory"])
    assert all(placed.groupby(placed).size() > 0)


def test_meta_training_support_and_query_share_no_performer_clip_or_sample(catalogue, shards):
    _, frames = shards
    training = len(catalogue.cohort.training_performers)
    for task in ("wave_hello", "clap_hands"):
        shard = frames[("meta_train", task)]
        support, query = (shard[shard["split"] == split] for split in ("support", "query"))
        assert not set(support["performer"]) & set(query["performer"])
        assert not set(support["clip"]) & set(query["clip"])
        assert not set(support["trajectory"]) & set(query["trajectory"])
        assert support["performer"].nunique() == training // 2 == query["performer"].nunique()
        # Whole trajectories: nothing is cut away.
        assert (shard.groupby("trajectory")["k"].min() == 0).all()


def test_the_performer_split_is_seeded_per_task():
    performers = [f"P{i:02d}" for i in range(1, 17)]
    first = support_performers(performers, 0.5, SEED, "wave_hello")
    assert first == support_performers(list(reversed(performers)), 0.5, SEED, "wave_hello")
    assert len(first) == 8
    others = {support_performers(performers, 0.5, seed, "wave_hello") for seed in range(5)}
    assert len(others) > 1
    assert support_performers(performers, 0.5, SEED, "clap_hands") != first
    # At least one a side, whatever the share.
    assert len(support_performers(["P01", "P02"], 0.1, SEED, "x")) == 1
    assert len(support_performers(["P01", "P02", "P03"], 0.9, SEED, "x")) == 2


def test_evaluation_splits_in_time_with_a_gap(catalogue, shards):
    _, frames = shards
    span = SETTINGS.window + SETTINGS.horizon
    for (partition, _task), shard in frames.items():
        if partition != "evaluation":
            continue
        for _, rows in shard.groupby("trajectory"):
            support = rows.loc[rows["split"] == "support", "k"].to_numpy()
            query = rows.loc[rows["split"] == "query", "k"].to_numpy()
            assert len(support) >= span and len(query) >= span
            assert support[0] == 0 and np.all(np.diff(support) == 1)
            assert np.all(np.diff(query) == 1)
            # No window plus horizon of the support reaches a query sample, and back.
            assert query[0] - support[-1] - 1 == SETTINGS.gap_samples >= span
            samples = support[-1] + 1 + SETTINGS.gap_samples + len(query)
            assert len(support) == int(SETTINGS.support_fraction * samples)


def test_both_arms_of_a_clip_split_alike(shards):
    _, frames = shards
    shard = frames[("evaluation", "lift_water_bucket_20kg")]
    for _, rows in shard.groupby("clip"):
        ranges = {
            arm: tuple(part.groupby("split")["k"].agg(["min", "max"]).to_numpy().ravel())
            for arm, part in rows.groupby("arm")
        }
        assert ranges["right"] == ranges["left"]


def test_a_lone_performer_or_several_takes(catalogue):
    # One training performer on a meta-training task: split in time like an evaluation.
    lone = library(catalogue, tasks=("wave_hello",), people=("P01", "S01"))
    frames = assemble(lone, catalogue, SETTINGS, SEED).shards()
    shard = frames[("meta_train", "wave_hello")]
    assert set(shard["split"]) == {"support", "query"} and set(shard["performer"]) == {"P01"}
    # Several takes: the first take is the support, the later ones the query.
    people = ("S01", "P01", "P02")
    takes = library(catalogue, tasks=("ok_gesture", "wave_hello"), people=people, takes=3)
    frames = assemble(takes, catalogue, SETTINGS, SEED).shards()
    shard = frames[("evaluation", "ok_gesture")]
    support = shard[shard["split"] == "support"]
    assert sorted(support["clip"].unique()) == [
        "synthetic/P01-ok_gesture-00",
        "synthetic/P02-ok_gesture-00",
        "synthetic/S01-ok_gesture-00",
    ]
    assert not set(support["clip"]) & set(shard.loc[shard["split"] == "query", "clip"])


def test_rules_are_counted_per_trajectory(catalogue):
    trajectories = collect_trajectories(library(catalogue), catalogue.tasks, SETTINGS)
    assignments = assign_splits(trajectory_index(trajectories.frame), catalogue, SETTINGS, SEED)
    rules = {(a.partition, a.rule) for a in assignments}
    assert rules == {("meta_train", "performer"), ("evaluation", "time")}
    assert [a.trajectory for a in assignments] == sorted(trajectories.frame["trajectory"].unique())


def test_planned_shards_are_the_shards_the_data_fill(catalogue, shards):
    _, frames = shards
    pairs = [(person, task) for person in catalogue.cohort.ids for task in TASKS]
    assert planned_shards(catalogue, pairs) == tuple(sorted(frames))
    assert planned_shards(catalogue, [("S01", "wave_hello")]) == (("evaluation", "wave_hello"),)


def test_normalisation_ignores_the_evaluation_rows(catalogue, shards):
    dataset, _ = shards
    subjects = {p.id for p in catalogue.cohort.evaluation_subjects}
    evaluation_tasks = {t.id for t in catalogue.tasks.evaluation_tasks}

    def distorted(recording):
        if recording.meta.performer in subjects or recording.meta.task in evaluation_tasks:
            table = recording.table.copy()
            for side in ("right", "left"):
                # dq is the backward difference of q: it is scaled by 5 with it.
                table[f"elbow_{side}_rad"] = 5.0 * table[f"elbow_{side}_rad"] - 2.0
            return dataclasses.replace(recording, table=table)
        return recording

    changed = assemble(map(distorted, library(catalogue)), catalogue, SETTINGS, SEED)
    assert changed.normalisation == dataset.normalisation
    assert not changed.rows["q"].equals(dataset.rows["q"])  # the evaluation rows did change
    assert not changed.rows["dq"].equals(dataset.rows["dq"])
    meta = dataset.rows[dataset.rows["partition"] == "meta_train"]
    assert dataset.normalisation.rows == len(meta)
    assert dataset.normalisation.q.mean == pytest.approx(meta["q"].mean())
    assert dataset.normalisation.dq.std == pytest.approx(meta["dq"].std(ddof=0))
