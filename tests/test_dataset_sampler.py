"""Windows and meta-batches cut from hand-made shards whose angles encode where each sample
came from: |q| = 1000 * trajectory number + k + 1, positive in support rows, negative in
query rows; dq = -2 q. A window that crossed a trajectory, a split or skipped a sample
would decode to an inconsistent run."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pandas as pd
import pytest
import torch

from exoadapt.dataset.contract import SHARD_COLUMNS, shard_path, write_table
from exoadapt.dataset.sampler import MetaBatchSampler, load_meta_batch_sampler, read_shards
from exoadapt.dataset.windows import (
    Normalisation,
    WindowSpec,
    trajectory_windows,
    window_starts,
)
from exoadapt.errors import InputError

RATE_HZ = 100.0
NORMALISATION = {"q": {"mean": 3.0, "std": 2.0}, "dq": {"mean": -1.0, "std": 4.0}}
SPEC = WindowSpec(window=4, horizon=3)


def trajectory_rows(task: str, number: int, support: int, query: int, arm: str = "right"):
    """One trajectory: ``support`` rows then ``query`` rows, angles encoding (number, k)."""
    k = np.arange(support + query)
    sign = np.where(k < support, 1.0, -1.0)
    q = sign * (1000.0 * number + k + 1)
    performer = f"P{number:02d}"
    return pd.DataFrame(
        {
            "trajectory": f"synthetic/{performer}-{task}-00/{arm}",
            "task": task,
            "category": "gesture",
            "performer": performer,
            "clip": f"synthetic/{performer}-{task}-00",
            "arm": arm,
            "k": k,
            "t": k / RATE_HZ,
            "q": q,
            "dq": -2.0 * q,
            "split": np.where(k < support, "support", "query"),
            "protocol": "meta_train",
        }
    ).astype(SHARD_COLUMNS)


def task_shard(task: str, first_number: int, lengths=((20, 15), (12, 18), (9, 25))):
    frames = [
        trajectory_rows(task, first_number + i, s, q, arm=("right", "left")[i % 2])
        for i, (s, q) in enumerate(lengths)
    ]
    return pd.concat(frames, ignore_index=True).sort_values(["trajectory", "k"], ignore_index=True)


@pytest.fixture(scope="module")
def shards() -> dict[str, pd.DataFrame]:
    return {task: task_shard(task, 10 * i + 1) for i, task in enumerate(["a", "b", "c", "d"])}


def manifest_for(entries=()) -> dict:
    return {
        "window": SPEC.window,
        "horizon": SPEC.horizon,
        "normalisation": copy.deepcopy(NORMALISATION),
        "seed": 5,
        "rate_hz": RATE_HZ,
        "shards": list(entries),
        "dropped": [],
    }


def sampler(shards, seed=7, tasks=3, support=5, query=6) -> MetaBatchSampler:
    return MetaBatchSampler.from_manifest(
        shards,
        manifest_for(),
        tasks_per_batch=tasks,
        support_windows=support,
        query_windows=query,
        seed=seed,
    )


def decode(x: torch.Tensor, y_rad: torch.Tensor):
    """Raw q of the inputs and target, as (number, k, sign) arrays."""
    q = x[..., 0].double() * 2.0 + 3.0
    q = torch.cat([q, y_rad.double()[..., None]], dim=-1).numpy()
    magnitude = np.rint(np.abs(q)).astype(np.int64)
    return magnitude // 1000, magnitude % 1000 - 1, np.sign(q)


def test_window_starts_never_cross_a_trajectory_or_a_split():
    frame = pd.concat(
        [trajectory_rows("a", 1, 10, 10), trajectory_rows("a", 2, 5, 10)], ignore_index=True
    )
    starts = window_starts(frame, WindowSpec(window=3, horizon=2))
    # Span 5: trajectory 1's support rows 0-9 -> starts 0-5, query rows 10-19 -> 10-15;
    # trajectory 2's support rows 20-24 -> 20 only, query rows 25-34 -> 25-30.
    assert starts["support"].tolist() == [0, 1, 2, 3, 4, 5, 20]
    assert starts["query"].tolist() == [10, 11, 12, 13, 14, 15, *range(25, 31)]


def test_a_gap_in_k_ends_a_run():
    frame = trajectory_rows("a", 1, 12, 0).drop(index=6).reset_index(drop=True)
    starts = window_starts(frame, WindowSpec(window=2, horizon=1))
    assert starts["support"].tolist() == [0, 1, 2, 3, 6, 7, 8]  # k 0-5, then k 7-11


def test_batch_windows_are_consecutive_samples_of_one_part(shards):
    for batch in [sampler(shards).batch(i) for i in range(4)]:
        for x, y_rad, sign in (
            (batch.support_x, batch.support_y_rad, 1.0),
            (batch.query_x, batch.query_y_rad, -1.0),
        ):
            number, k, signs = decode(x, y_rad)
            assert np.all(signs == sign)  # support from support rows, query from query rows
            assert np.all(number == number[..., :1])  # one trajectory per window and target
            steps = np.diff(k, axis=-1)
            assert np.all(steps[..., :-1] == 1)  # consecutive inputs
            assert np.all(steps[..., -1] == SPEC.horizon)  # target horizon steps ahead
        for task, numbers in zip(
            batch.task_ids, decode(batch.query_x, batch.query_y_rad)[0], strict=True
        ):
            expected = {10 * "abcd".index(task) + 1 + i for i in range(3)}
            assert set(numbers[:, 0]) <= expected  # windows of the batch's own task


def test_shapes_and_types_are_fixed(shards):
    stream = iter(sampler(shards, tasks=4, support=5, query=6))
    for _ in range(3):
        batch = next(stream)
        assert batch.support_x.shape == (4, 5, SPEC.window, 2)
        assert batch.query_x.shape == (4, 6, SPEC.window, 2)
        assert batch.support_y.shape == batch.support_y_rad.shape == (4, 5)
        assert batch.query_y.shape == batch.query_y_rad.shape == (4, 6)
        assert {t.dtype for t in (batch.support_x, batch.query_y)} == {torch.float32}
        assert len(set(batch.task_ids)) == 4  # tasks without replacement
    for windows in batch.support_x.flatten(2):  # windows of a task drawn without replacement
        assert len(torch.unique(windows, dim=0)) == 5


def test_normalisation_uses_the_manifest_numbers(shards):
    batch = sampler(shards).batch(0)
    q_raw = batch.support_x[..., 0].double() * 2.0 + 3.0
    dq_raw = batch.support_x[..., 1].double() * 4.0 - 1.0
    assert torch.allclose(dq_raw, -2.0 * q_raw, rtol=1e-5)
    target = (batch.support_y_rad.double() - 3.0) / 2.0
    assert torch.allclose(batch.support_y.double(), target, rtol=1e-5)
    normalisation = Normalisation.from_manifest(manifest_for())
    assert normalisation.angle_rad(batch.query_y).allclose(batch.query_y_rad, rtol=1e-5)


def test_same_seed_same_batches_other_seed_other_batches(shards):
    first = [sampler(shards, seed=7).batch(i) for i in range(3)]
    again = list(itertools.islice(sampler(shards, seed=7), 3))
    other = sampler(shards, seed=8).batch(0)
    for one, two in zip(first, again, strict=True):
        assert one.task_ids == two.task_ids
        assert torch.equal(one.support_x, two.support_x)
        assert torch.equal(one.query_y, two.query_y)
    assert not torch.equal(first[0].support_x, first[1].support_x)
    assert not (
        other.task_ids == first[0].task_ids and torch.equal(other.query_x, first[0].query_x)
    )
    resumed = next(sampler(shards, seed=7).iterate(start=2))
    assert torch.equal(resumed.support_x, first[2].support_x)


def test_too_few_tasks_is_a_clear_error(shards):
    with pytest.raises(ValueError, match=r"tasks_per_batch=5 but the shards hold only 4 task"):
        sampler(shards, tasks=5)


def test_too_few_windows_is_refused_naming_the_task(shards):
    short = {**shards, "e": task_shard("e", 41, lengths=((8, 30),))}  # 8 - 7 + 1 = 2 support
    with pytest.raises(ValueError, match=r"e \(2 support, 24 query\)"):
        sampler(short, support=3)


def test_missing_manifest_key_is_named():
    manifest = manifest_for()
    del manifest["normalisation"]["dq"]["std"]
    with pytest.raises(InputError, match=r"manifest.json: normalisation.dq.std: missing key"):
        Normalisation.from_manifest(manifest)


def test_shards_read_from_disk_give_the_same_batches(shards, tmp_path, write_meta_train_shards):
    manifest = manifest_for(write_meta_train_shards(tmp_path, shards))
    loaded = load_meta_batch_sampler(
        tmp_path, manifest, tasks_per_batch=3, support_windows=5, query_windows=6, seed=7
    )
    assert torch.equal(loaded.batch(1).query_x, sampler(shards).batch(1).query_x)
    with pytest.raises(InputError, match="no shards of partition 'evaluation'"):
        read_shards(tmp_path, manifest, "evaluation")


def test_a_changed_shard_is_named(shards, tmp_path, write_meta_train_shards):
    manifest = manifest_for(write_meta_train_shards(tmp_path, shards))
    changed = shard_path(tmp_path, "meta_train", "c")
    write_table(shards["c"].assign(q=shards["c"]["q"] + 1.0), changed, SHARD_COLUMNS)
    with pytest.raises(InputError, match=r"meta_train/c\.parquet: sha256 .* differs"):
        read_shards(tmp_path, manifest, "meta_train")


def test_trajectory_windows_cut_every_window_of_each_part():
    frame = trajectory_rows("a", 3, 12, 20)
    cut = trajectory_windows(frame, SPEC, Normalisation.from_manifest(manifest_for()))
    assert len(cut.support) == 12 - SPEC.span + 1 and len(cut.query) == 20 - SPEC.span + 1
    assert cut.support.x.shape == (len(cut.support), SPEC.window, 2)
    assert cut.query.target_k.tolist() == list(range(12 + SPEC.span - 1, 32))
    assert torch.all(cut.query.y_rad < 0) and torch.all(cut.support.y_rad > 0)
    assert cut.support_sequence.shape == (12, 2)
    longer = trajectory_windows(frame, WindowSpec(4, 10), Normalisation(3.0, 2.0, -1.0, 4.0))
    assert len(longer.query) == 20 - 14 + 1 and len(longer.support) == 0
    assert longer.support.x.shape == (0, 4, 2)


def test_rollout_windows_carry_their_whole_future_inside_their_split(shards):
    one_step = WindowSpec(window=4, horizon=1)
    rolled = MetaBatchSampler(
        shards,
        one_step,
        Normalisation.from_manifest(manifest_for()),
        tasks_per_batch=3,
        support_windows=5,
        query_windows=6,
        seed=7,
        rollout_steps=9,
    )
    batch = rolled.batch(2)
    assert batch.query_future.shape == (3, 6, 9)
    torch.testing.assert_close(batch.query_future[..., 0], batch.query_y)
    # Decoded, each future is the next 9 samples of the window's own trajectory, all query.
    q = batch.query_future.double() * 2.0 + 3.0
    magnitude = np.rint(np.abs(q.numpy())).astype(np.int64)
    number, k = magnitude // 1000, magnitude % 1000 - 1
    window_number, window_k, _ = decode(batch.query_x, batch.query_y_rad)
    assert (number == window_number[..., -1:]).all()
    np.testing.assert_array_equal(k, window_k[..., -2:-1] + np.arange(1, 10))
    assert (q.numpy() < 0).all()  # query angles are negative in this encoding
    support = batch.support_future.double().numpy() * 2.0 + 3.0
    assert batch.support_future.shape == (3, 5, 9) and (support > 0).all()
    torch.testing.assert_close(batch.support_future[..., 0], batch.support_y)
    with pytest.raises(ValueError, match="rollout_steps"):
        MetaBatchSampler(
            shards, SPEC, Normalisation.from_manifest(manifest_for()), tasks_per_batch=3,
            support_windows=5, query_windows=6, seed=7, rollout_steps=2,
        )  # fmt: skip
