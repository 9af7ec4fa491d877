"""The evaluation: cutting the evaluation set, rollouts and baselines, batched adaptation
and training from scratch against their one-trajectory references, the statistics, and
the whole rule's files and MLflow run on a tiny dataset."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from scipy import stats

from exoadapt.dataset.contract import SHARD_COLUMNS
from exoadapt.dataset.windows import Normalisation
from exoadapt.errors import InputError
from exoadapt.evaluation.data import build_evaluation_set, evenly_spaced
from exoadapt.evaluation.forecast import (
    NetworkModel,
    adaptation_path,
    constant_velocity,
    initial_parameters,
    network_forecast,
    rollout,
    scratch_parameters,
    zero_order_hold,
)
from exoadapt.evaluation.pipeline import (
    BaselineFiles,
    EvaluationFiles,
    NetworkFiles,
    run_baseline_evaluation,
    run_evaluation,
    run_network_evaluation,
)
from exoadapt.evaluation.primitives import ProMPSettings
from exoadapt.evaluation.report import headline, summarise
from exoadapt.evaluation.run import PER_TRAJECTORY_COLUMNS
from exoadapt.evaluation.settings import EvaluationSettings
from exoadapt.evaluation.statistics import mean_interval, unit_means
from exoadapt.meta.checkpoint import ModelFile, write_model_file
from exoadapt.meta.maml import MAML, MAMLConfig, adapt, loss_at
from exoadapt.model.network import NetworkConfig
from exoadapt.model.rollout import VelocityRule
from exoadapt.motion.clip import sha256_of
from exoadapt.tracking.runs import Store
from exoadapt.tracking.store import StoreLayout, initialise_store, write_store_record

NORM = Normalisation(q_mean=1.0, q_std=0.4, dq_mean=0.0, dq_std=2.0)
RATE = 100.0
VELOCITY = VelocityRule.of(NORM, RATE)
SMALL = NetworkConfig(window=8, latent_dim=4, conv_channels=3, mlp_hidden=(8,), encoder_hidden=(8,))
SMALL_MAML = MAMLConfig(tasks_per_batch=2, support_windows=6, query_windows=6, inner_steps=2)


def trajectory(
    performer: str, task: str, arm: str, protocol: str, length: int, frequency: float = 0.7
) -> pd.DataFrame:
    """A sinusoid split in time like the dataset's evaluation trajectories: the support
    first, a gap, then the query; dq the backward difference."""
    k = np.arange(length)
    phase = (sum(map(ord, performer + task + arm)) % 17) / 3.0
    q_full = 1.0 + 0.5 * np.sin(2 * np.pi * frequency * np.arange(length + 1) / RATE + phase)
    q, dq = q_full[1:], np.diff(q_full) * RATE
    support_end, gap = length // 2, 9
    split = np.where(k < support_end, "support", "query")
    keep = (k < support_end) | (k >= support_end + gap)
    clip = f"synthetic/{performer}-{task}-00"
    frame = pd.DataFrame(
        {
            "trajectory": f"{clip}/{arm}",
            "task": task,
            "category": "gesture",
            "performer": performer,
            "clip": clip,
            "arm": arm,
            "k": k,
            "t": k / RATE,
            "q": q,
            "dq": dq,
            "split": split,
            "protocol": protocol,
        }
    )
    return frame[keep].astype(SHARD_COLUMNS)


def evaluation_shards(long: int = 160) -> dict[str, pd.DataFrame]:
    parts = {
        "reach": [
            trajectory("S01", "reach", "right", "seen_task_unseen_user", long),
            trajectory("S01", "reach", "left", "seen_task_unseen_user", long),
            trajectory("S02", "reach", "right", "seen_task_unseen_user", long),
        ],
        "wave": [
            trajectory("S01", "wave", "right", "unseen_task_unseen_user", long, 1.3),
            trajectory("S02", "wave", "right", "unseen_task_unseen_user", long, 1.1),
            trajectory("S03", "wave", "right", "unseen_task_unseen_user", long, 0.9),
            trajectory("P01", "wave", "right", "unseen_task_seen_user", long, 1.2),
            trajectory("P02", "wave", "right", "unseen_task_seen_user", long, 1.0),
            # Too short a query for the longest horizon: left out, and listed.
            trajectory("P03", "wave", "right", "unseen_task_seen_user", 40),
        ],
    }
    return {task: pd.concat(frames, ignore_index=True) for task, frames in parts.items()}


def test_evenly_spaced_positions():
    np.testing.assert_array_equal(evenly_spaced(3, 5), [0, 2, 4])
    np.testing.assert_array_equal(evenly_spaced(5, 5), np.arange(5))
    np.testing.assert_array_equal(evenly_spaced(5, 2), [0, 1, 0, 1, 0])
    with pytest.raises(ValueError):
        evenly_spaced(3, 0)


def test_the_evaluation_set_cuts_support_and_query_apart():
    shards = evaluation_shards()
    data = build_evaluation_set(
        shards, NORM, window=8, max_horizon=20, support_windows=12, query_starts=5, rate_hz=RATE
    )
    names = [info.trajectory for info in data.trajectories]
    assert names == sorted(names) and len(names) == 8
    assert data.excluded == (
        (
            "synthetic/P03-wave-00/right",
            "query part shorter than one window and the longest horizon (28 samples)",
        ),
    )
    assert data.support_x.shape == (8, 12, 8, 2) and data.query_x.shape == (8, 5, 8, 2)
    assert data.future_rad.shape == (8, 5, 20)
    frame = pd.concat(shards.values())
    one = frame[frame["trajectory"] == names[0]].sort_values("k")
    support = one[one["split"] == "support"]
    query = one[one["split"] == "query"]
    # Every demonstration angle is a support angle; every scored future angle is a query
    # one, at the right distance after the window.
    support_angles = NORM.angle_rad(data.support_x[0][..., 0].double()).numpy()
    assert np.isin(np.round(support_angles, 5), np.round(support.q.to_numpy(), 5)).all()
    np.testing.assert_allclose(data.support_q[0], support.q.to_numpy())
    query_q = query.q.to_numpy()
    first = NORM.angle_rad(data.query_x[0, 0, :, 0].double()).numpy()
    np.testing.assert_allclose(first, query_q[:8], atol=1e-6)
    np.testing.assert_allclose(data.future_rad[0, 0].numpy(), query_q[8:28], atol=1e-6)
    last = data.future_rad[0, -1, -1].item()
    assert last == pytest.approx(query_q[-1], abs=1e-6)  # the last start reaches the end
    assert data.trajectories[0].unit == "P01/wave"
    # With futures for rollout adaptation, each demonstration window's next angles.
    rolled = build_evaluation_set(
        shards, NORM, window=8, max_horizon=20, support_windows=12, query_starts=5,
        rate_hz=RATE, support_rollout=6,
    )  # fmt: skip
    future = NORM.angle_rad(rolled.support_future[0].double()).numpy()
    last = NORM.angle_rad(rolled.support_x[0, :, -1, 0].double()).numpy()
    support_q = support.q.to_numpy()
    for window_last, ahead in zip(last, future, strict=True):
        at = int(np.argmin(np.abs(support_q - window_last)))
        np.testing.assert_allclose(ahead, support_q[at + 1 : at + 7], atol=1e-5)
    torch.testing.assert_close(rolled.support_future[..., 0], rolled.support_y)


def windows_of(q: np.ndarray) -> torch.Tensor:
    """(N, W, 2) normalised windows of angle sequences q (N, W + 1): dq backward."""
    dq = np.diff(q, axis=-1) * RATE
    return torch.from_numpy(NORM.features(q[:, 1:], dq))


def test_rollout_of_exact_one_step_rules_equals_the_closed_form_baselines():
    rng = np.random.default_rng(0)
    q = 1.0 + np.cumsum(rng.normal(0, 0.01, (6, 9)), axis=1)
    x = windows_of(q)

    def hold(window):
        return window[..., -1, 0]

    def extrapolate(window):  # constant velocity, one step, in normalised units
        return 2 * window[..., -1, 0] - window[..., -2, 0]

    torch.testing.assert_close(
        rollout(hold, x, 7, NORM, RATE), zero_order_hold(x, 7, NORM), atol=1e-6, rtol=0
    )
    torch.testing.assert_close(
        rollout(extrapolate, x, 7, NORM, RATE),
        constant_velocity(x, 7, NORM, RATE),
        atol=1e-5,
        rtol=0,
    )


def test_rolled_windows_carry_the_backward_difference_velocity():
    seen = []

    def step(window):
        seen.append(window.clone())
        return window[..., -1, 0] + 0.1  # normalised: +0.04 rad per step

    x = windows_of(np.linspace(1.0, 1.2, 9)[None])
    rollout(step, x, 3, NORM, RATE)
    rolled = seen[-1][0]
    velocity = rolled[-1, 1] * NORM.dq_std + NORM.dq_mean
    assert float(velocity) == pytest.approx(0.1 * NORM.q_std * RATE, rel=1e-5)
    torch.testing.assert_close(rolled[:-2], x[0, 2:])  # the window slid by the steps taken


@pytest.fixture(scope="module")
def learner() -> MAML:
    return MAML(SMALL, SMALL_MAML, seed=3)


def demos(count: int = 3, windows: int = 6):
    generator = torch.Generator().manual_seed(5)
    x = torch.randn(count, windows, SMALL.window, 2, generator=generator) * 0.3
    y = torch.randn(count, windows, generator=generator) * 0.3
    return x, y


def test_the_batched_adaptation_path_is_deployment_adapt_per_trajectory(learner):
    model = NetworkModel.of(ModelFile.of(learner), VELOCITY)
    sx, sy = demos()
    path = adaptation_path(model, sx, sy, 3)
    assert len(path) == 4
    for trajectory in range(3):
        for steps in (0, 1, 3):
            alone = adapt(
                learner.network,
                model.params,
                sx[trajectory],
                sy[trajectory],
                steps=steps,
                rates=model.rates,
            )
            for name, value in alone.items():
                # float32 sums in another order (batched against one at a time): a clean
                # CI run on a loaded machine saw 1.3e-6 after three steps, so 1e-6 flaked.
                torch.testing.assert_close(
                    path[steps][name][trajectory], value, atol=1e-5, rtol=1e-5
                )


def test_a_rollout_model_adapts_on_the_demonstrations_rollouts():
    config = replace(SMALL_MAML, rollout_steps=3)
    trained = MAML(SMALL, config, seed=3, velocity=VELOCITY)
    model = NetworkModel.of(ModelFile.of(trained), VELOCITY)
    assert model.rule == VELOCITY and model.rollout_steps == 3
    sx, sy = demos()
    future = sy.unsqueeze(-1) + 0.01 * torch.arange(4.0)  # one more than the model reads
    path = adaptation_path(model, sx, sy, 2, future)
    for trajectory in range(3):
        alone = trained.adapt(sx[trajectory], sy[trajectory], 2, future[trajectory, :, :3])
        for name, value in alone.items():
            torch.testing.assert_close(path[2][name][trajectory], value, atol=1e-6, rtol=1e-5)
    with pytest.raises(ValueError, match="3-step rollouts"):
        adaptation_path(model, sx, sy, 2, future[..., :2])


def test_scratch_training_is_adam_on_each_demonstration_alone(learner):
    sx, sy = demos(2)
    start = initial_parameters(learner.network, seed=11)
    batched = scratch_parameters(learner.network, start, sx, sy, steps=4, lr=0.01)
    for trajectory in range(2):
        params = {k: v.clone().requires_grad_(True) for k, v in start.items()}
        optimiser = torch.optim.Adam(params.values(), lr=0.01)
        for _ in range(4):
            optimiser.zero_grad()
            s_x, s_y = sx[trajectory], sy[trajectory]
            loss_at(learner.network, params, s_x, s_y, s_x, s_y, None).total.backward()
            optimiser.step()
        for name, value in params.items():
            torch.testing.assert_close(
                batched[name][trajectory], value.detach(), atol=1e-5, rtol=1e-4
            )
    # Fresh weights come from the seed alone.
    again = initial_parameters(learner.network, seed=11)
    assert all(torch.equal(start[k], again[k]) for k in start)


def test_each_trajectory_is_forecast_from_its_own_windows_and_parameters(learner):
    model = NetworkModel.of(ModelFile.of(learner), VELOCITY)
    sx, sy = demos(2)
    qx = torch.randn(2, 4, SMALL.window, 2, generator=torch.Generator().manual_seed(8))
    params = adaptation_path(model, sx, sy, 1)[1]
    forecast = network_forecast(model.network, params, sx, sy, qx, 5, NORM, RATE)
    assert forecast.shape == (2, 4, 5)
    # Batched over trajectories, none reads another's windows.
    changed = qx.clone()
    changed[1] += 1.0
    again = network_forecast(model.network, params, sx, sy, changed, 5, NORM, RATE)
    torch.testing.assert_close(again[0], forecast[0])


def test_intervals_are_student_t_over_unit_means():
    values = np.array([1.0, 2.0, 4.0, 7.0])
    interval = mean_interval(values, 0.95)
    low, high = stats.t.interval(0.95, 3, loc=values.mean(), scale=stats.sem(values))
    assert (interval.low, interval.high, interval.n) == (pytest.approx(low), pytest.approx(high), 4)
    assert np.isnan(mean_interval([3.0], 0.95).low)
    names, means = unit_means(np.array([1.0, 3.0, 5.0]), ["b", "a", "a"])
    assert names == ("a", "b") and means.tolist() == [4.0, 1.0]


def scores(meta_error: float) -> pd.DataFrame:
    rows = []
    for unit in ("S01/wave", "S02/wave", "S03/wave"):
        wobble = 0.001 * int(unit[2])
        for method, steps, error in (
            ("meta", 5, meta_error + wobble),
            ("pretrain_finetune", 5, 0.02 + wobble),
            ("pretrain_finetune", 4, 0.0001),
            ("scratch", 300, 0.03),
            ("promp", 0, 0.025 + wobble),
            ("zero_order_hold", 0, 0.05),
            ("constant_velocity", 0, 0.015 - wobble),
        ):
            rows.append(
                {
                    "trajectory": f"{unit}/right",
                    "unit": unit,
                    "protocol": "unseen_task_unseen_user",
                    "task": "wave",
                    "performer": unit[:3],
                    "arm": "right",
                    "method": method,
                    "steps": steps,
                    "horizon_ms": 100,
                    "rmse_rad": error,
                }
            )
    return pd.DataFrame(rows)


def test_the_headline_compares_paired_units_at_the_deployment_steps():
    settings = EvaluationSettings()
    won = headline(scores(0.005), settings)
    assert won["meta_beats_every_baseline"] and won["meta_beats_every_baseline_ci"]
    # pretrain + fine-tune is compared at the same 5 steps, not its better 4-step entry.
    assert won["baselines"]["pretrain_finetune"]["steps"] == 5
    assert won["baselines"]["scratch"]["steps"] == 300
    lost = headline(scores(0.0175), settings)  # worse than constant velocity
    assert not lost["meta_beats_every_baseline"]
    assert not lost["baselines"]["constant_velocity"]["meta_lower_mean"]
    assert lost["baselines"]["zero_order_hold"]["meta_lower_ci"]
    table = summarise(scores(0.005), 0.95)
    row = table[(table["method"] == "zero_order_hold")].iloc[0]
    assert row["rmse_deg"] == pytest.approx(np.degrees(0.05)) and row["units"] == 3


def test_settings_refuse_inconsistent_values():
    with pytest.raises(ValueError, match="headline_horizon_ms"):
        EvaluationSettings(horizons_ms=(10, 50), headline_horizon_ms=100)
    with pytest.raises(ValueError, match="whole number of samples"):
        EvaluationSettings(horizons_ms=(15, 100)).horizon_samples(100.0)
    with pytest.raises(ValueError, match="headline_steps"):
        EvaluationSettings(max_steps=3, headline_steps=5)


# --- The rule's work, end to end -------------------------------------------------------
TINY = EvaluationSettings(
    horizons_ms=(10, 50, 100),
    max_steps=2,
    support_windows=8,
    query_starts=4,
    scratch_steps=3,
    chunk=3,
    headline_steps=1,
    promp=ProMPSettings(),
)


@pytest.fixture
def evaluation_inputs(tmp_path, write_meta_train_shards):
    root = tmp_path / "dataset"
    entries = write_meta_train_shards(root, evaluation_shards(), partition="evaluation")
    manifest = {
        "window": SMALL.window,
        "horizon": 1,
        "rate_hz": RATE,
        "normalisation": {"q": {"mean": 1.0, "std": 0.4}, "dq": {"mean": 0.0, "std": 2.0}},
        "shards": entries,
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
    meta, pretrain = tmp_path / "meta.pt", tmp_path / "pretrain.pt"
    write_model_file(meta, ModelFile.of(MAML(SMALL, SMALL_MAML, seed=1)))
    write_model_file(pretrain, ModelFile.of(MAML(SMALL, SMALL_MAML, seed=2)))
    layout = StoreLayout(
        database=tmp_path / "mlflow/mlflow.db", artifact_root=tmp_path / "mlflow/a"
    )
    ready = tmp_path / "mlflow/store.ready"
    write_store_record(initialise_store(layout, ["evaluation"]), ready)
    return root, meta, pretrain, ready


def files_under(out: Path, root: Path, meta: Path, pretrain: Path, ready: Path | None):
    return EvaluationFiles(
        dataset_dir=root,
        meta_model=meta,
        pretrain_model=pretrain,
        per_trajectory=out / "per_trajectory.csv",
        table=out / "errors.csv",
        summary=out / "summary.json",
        figure=out / "evaluation.png",
        store_ready=ready,
    )


def test_the_rule_writes_its_tables_and_logs_them_to_mlflow(evaluation_inputs, tmp_path):
    root, meta, pretrain, ready = evaluation_inputs
    files = files_under(tmp_path / "one", root, meta, pretrain, ready)
    document = run_evaluation(files, TINY, seed=7, dpi=60)
    per_trajectory = pd.read_csv(files.per_trajectory)
    assert tuple(per_trajectory.columns) == PER_TRAJECTORY_COLUMNS
    # 8 scored trajectories x 3 horizons x (2 adapted methods x 3 step counts + 4 others)
    assert len(per_trajectory) == 8 * 3 * (2 * 3 + 4)
    assert np.isfinite(per_trajectory["rmse_rad"]).all()
    table = pd.read_csv(files.table)
    assert set(table["protocol"]) == {
        "seen_task_unseen_user",
        "unseen_task_seen_user",
        "unseen_task_unseen_user",
    }
    unseen = table[(table["protocol"] == "unseen_task_unseen_user")]
    assert (unseen["units"] == 3).all()
    summary = json.loads(files.summary.read_text())
    assert summary == json.loads(json.dumps(document))
    assert summary["headline"]["units"] == 3 and summary["headline"]["steps"] == 1
    assert summary["excluded"][0]["trajectory"] == "synthetic/P03-wave-00/right"
    assert files.figure.stat().st_size > 0
    store = Store.from_sentinel(ready)
    (run,) = store.client().search_runs([store.experiment_id("evaluation")])
    assert run.info.status == "FINISHED"
    metrics = run.data.metrics
    assert "rmse_deg/unseen_task_unseen_user/meta/100ms" in metrics
    history = store.client().get_metric_history(
        run.info.run_id, "rmse_deg/unseen_task_unseen_user/meta/100ms"
    )
    assert sorted(m.step for m in history) == [0, 1, 2]
    artifacts = {a.path for a in store.client().list_artifacts(run.info.run_id)}
    assert {"errors.csv", "per_trajectory.csv", "summary.json", "plots"} <= artifacts
    # Reproducible: a rerun gives the same bytes.
    again = files_under(tmp_path / "two", root, meta, pretrain, None)
    run_evaluation(again, TINY, seed=7, dpi=60)
    assert again.per_trajectory.read_bytes() == files.per_trajectory.read_bytes()
    assert again.table.read_bytes() == files.table.read_bytes()


def test_the_baselines_scored_apart_give_the_very_numbers_of_one_job(evaluation_inputs, tmp_path):
    # Rule evaluate_baselines scores every method but meta while meta-training runs; rule
    # evaluate adds meta. The tables must be those of scoring everything in one job.
    root, meta, pretrain, _ = evaluation_inputs
    whole = files_under(tmp_path / "whole", root, meta, pretrain, None)
    run_evaluation(whole, TINY, seed=7, dpi=60)
    baselines = tmp_path / "baselines.parquet"
    rows = run_baseline_evaluation(BaselineFiles(root, pretrain, baselines), TINY, seed=7)
    assert "meta" not in set(rows["method"]) and "pretrain_finetune" in set(rows["method"])
    joined = replace(
        files_under(tmp_path / "joined", root, meta, pretrain, None), baselines=baselines
    )
    run_evaluation(joined, TINY, seed=7, dpi=60)
    for name in ("per_trajectory", "table", "summary"):
        assert getattr(joined, name).read_bytes() == getattr(whole, name).read_bytes(), name
    # Baselines from other inputs (here another seed) are not used: scored again, the same.
    run_baseline_evaluation(BaselineFiles(root, pretrain, baselines), TINY, seed=8)
    stale = replace(
        files_under(tmp_path / "stale", root, meta, pretrain, None), baselines=baselines
    )
    run_evaluation(stale, TINY, seed=7, dpi=60)
    assert stale.per_trajectory.read_bytes() == whole.per_trajectory.read_bytes()
    # A file that is not the rule's is an error naming it.
    pd.DataFrame({"x": [1.0]}).to_parquet(baselines)
    with pytest.raises(InputError, match=r"baselines\.parquet.*provenance"):
        run_evaluation(replace(stale, per_trajectory=tmp_path / "x.csv"), TINY, seed=7, dpi=60)


def test_a_bad_model_file_is_named_and_leaves_no_output(evaluation_inputs, tmp_path):
    root, meta, _, _ = evaluation_inputs
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a model")
    files = files_under(tmp_path / "out", root, meta, broken, None)
    with pytest.raises(InputError, match=r"broken\.pt: not a readable model file"):
        run_evaluation(files, TINY, seed=7, dpi=60)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_model_of_another_window_is_refused(evaluation_inputs, tmp_path):
    root, meta, _, _ = evaluation_inputs
    other = tmp_path / "other.pt"
    config = replace(SMALL, window=6)
    write_model_file(other, ModelFile.of(MAML(config, SMALL_MAML, seed=2)))
    files = files_under(tmp_path / "out", root, meta, other, None)
    with pytest.raises(ValueError, match="windows of 6"):
        run_evaluation(files, TINY, seed=7, dpi=60)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_models_trained_on_rollouts_are_evaluated_on_their_own_loss(evaluation_inputs, tmp_path):
    root, _, _, _ = evaluation_inputs
    config = replace(SMALL_MAML, rollout_steps=3)
    meta, pretrain = tmp_path / "meta3.pt", tmp_path / "pretrain3.pt"
    for path, seed in ((meta, 1), (pretrain, 2)):
        write_model_file(path, ModelFile.of(MAML(SMALL, config, seed=seed, velocity=VELOCITY)))
    files = files_under(tmp_path / "rolled", root, meta, pretrain, None)
    document = run_evaluation(files, TINY, seed=7, dpi=60)
    per_trajectory = pd.read_csv(files.per_trajectory)
    assert np.isfinite(per_trajectory["rmse_rad"]).all()
    # The longer demonstration windows leave every trajectory in.
    assert [e["trajectory"] for e in document["excluded"]] == ["synthetic/P03-wave-00/right"]


# --- The protocol on real recordings ---------------------------------------------------
def _box_lift(boxlift_retargeted, task=None):
    import dataclasses

    from exoadapt.dataset.build import ClipFiles, read_recordings

    motion, _, table = boxlift_retargeted
    (recording,) = read_recordings([ClipFiles("pyomeca_c3d", "boxlift", motion, table)])
    if task is not None:
        recording = dataclasses.replace(
            recording, meta=dataclasses.replace(recording.meta, task=task)
        )
    return recording


def test_a_real_recording_is_cut_as_the_dataset_cuts_evaluation_trajectories(
    boxlift_retargeted,
):
    from exoadapt.dataset.settings import DatasetSettings
    from exoadapt.evaluation.recordings import REAL_PROTOCOL, real_trajectories

    settings = DatasetSettings(rate_hz=100.0, window=20, horizon=1)
    real = real_trajectories([_box_lift(boxlift_retargeted)], settings)
    # The right arm, the one the markers cover; the left is unsolved throughout.
    assert real.count == 1
    assert real.excluded == (("pyomeca_c3d/boxlift/left", real.excluded[0][1]),)
    assert real.excluded[0][1].startswith("nan: 580 of 580")
    rows = real.rows
    assert tuple(rows.columns) == tuple(SHARD_COLUMNS)
    assert set(rows["protocol"]) == {REAL_PROTOCOL} and rows["performer"].iloc[0] == (
        "pyomeca_boxlift"
    )
    support, query = rows[rows["split"] == "support"], rows[rows["split"] == "query"]
    samples = 579  # the table's rows less the first (it only gives the first dq)
    assert support["k"].tolist() == list(range(samples // 2))
    assert query["k"].min() == samples // 2 + settings.gap_samples
    assert query["k"].max() == samples - 1
    # A clip with a task of the catalogue is the dataset's already: never scored twice.
    tagged = real_trajectories([_box_lift(boxlift_retargeted, "lift_box_15kg")], settings)
    assert tagged.count == 0 and "in the dataset already" in tagged.excluded[0][1]


def test_the_rule_scores_real_recordings_zero_shot_and_adapted(
    evaluation_inputs, boxlift_retargeted, tmp_path
):
    from exoadapt.dataset.build import ClipFiles

    root, meta, pretrain, _ = evaluation_inputs
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["drop_rules"] = {"min_samples": 100, "max_velocity_rad_s": 20.0}
    manifest["split"] = {"support_fraction": 0.5, "support_performer_share": 0.5}
    (root / "manifest.json").write_text(json.dumps(manifest))
    motion, _, table = boxlift_retargeted
    files = replace(
        files_under(tmp_path / "out", root, meta, pretrain, None),
        recordings=(ClipFiles("pyomeca_c3d", "boxlift", motion, table),),
    )
    document = run_evaluation(files, TINY, seed=7, dpi=60)
    errors = pd.read_csv(files.table)
    real = errors[errors["protocol"] == "real_recording"]
    assert set(real["method"]) == {
        "meta",
        "pretrain_finetune",
        "scratch",
        "promp",
        "zero_order_hold",
        "constant_velocity",
    }
    assert (real["units"] == 1).all() and np.isfinite(real["rmse_deg"]).all()
    on_real = document["real_recordings"]
    assert on_real["zero_shot"]["steps"] == 0 and on_real["adapted"]["steps"] == 1
    assert on_real["adapted"]["protocol"] == "real_recording"
    assert "pyomeca_c3d/boxlift/left" in {e["trajectory"] for e in document["excluded"]}
    # The synthetic protocols are scored as before.
    assert document["headline"]["protocol"] == "unseen_task_unseen_user"
    # Off: not scored.
    off = run_evaluation(
        replace(
            files,
            per_trajectory=tmp_path / "off.csv",
            table=tmp_path / "off_errors.csv",
            summary=tmp_path / "off.json",
            figure=tmp_path / "off.png",
        ),
        replace(TINY, real_recordings=False),
        seed=7,
        dpi=60,
    )
    assert off["real_recordings"] is None


def test_the_compute_matched_baseline_is_scored_and_compared_as_pretrain_finetune_is(
    evaluation_inputs, tmp_path
):
    root, meta, pretrain, _ = evaluation_inputs
    matched = tmp_path / "matched.pt"
    write_model_file(matched, ModelFile.of(MAML(SMALL, SMALL_MAML, seed=3)))
    whole = replace(
        files_under(tmp_path / "whole", root, meta, pretrain, None), matched_model=matched
    )
    document = run_evaluation(whole, TINY, seed=7, dpi=60)
    per_trajectory = pd.read_csv(whole.per_trajectory)
    mine = per_trajectory[per_trajectory["method"] == "pretrain_matched_finetune"]
    assert sorted(set(mine["steps"])) == [0, 1, 2] and len(mine) == 8 * 3 * 3
    theirs = per_trajectory[per_trajectory["method"] == "pretrain_finetune"]
    assert not np.array_equal(mine["rmse_rad"].to_numpy(), theirs["rmse_rad"].to_numpy())
    compared = document["headline"]["baselines"]["pretrain_matched_finetune"]
    assert compared["steps"] == TINY.headline_steps  # at the meta network's steps
    assert document["provenance"]["matched_model_sha256"] == sha256_of(matched)
    # Scored apart by rule evaluate_baselines: the very numbers of one job.
    baselines = tmp_path / "baselines.parquet"
    rows = run_baseline_evaluation(
        BaselineFiles(root, pretrain, baselines, matched_model=matched), TINY, seed=7
    )
    assert "pretrain_matched_finetune" in set(rows["method"])
    joined = replace(whole, per_trajectory=tmp_path / "joined.csv", baselines=baselines)
    run_evaluation(joined, TINY, seed=7, dpi=60)
    assert joined.per_trajectory.read_bytes() == whole.per_trajectory.read_bytes()
    # Baselines scored without it are not the ones this evaluation needs: scored again.
    run_baseline_evaluation(BaselineFiles(root, pretrain, baselines), TINY, seed=7)
    again = replace(joined, per_trajectory=tmp_path / "again.csv")
    run_evaluation(again, TINY, seed=7, dpi=60)
    assert again.per_trajectory.read_bytes() == whole.per_trajectory.read_bytes()


def test_a_training_seeds_networks_are_scored_as_the_studys_are(evaluation_inputs, tmp_path):
    """Rule seed_evaluate: the three networks' rows, the very numbers the study's evaluation
    gives the same models, and none of the untrained baselines."""
    root, meta, pretrain, _ = evaluation_inputs
    matched = tmp_path / "matched.pt"
    write_model_file(matched, ModelFile.of(MAML(SMALL, SMALL_MAML, seed=3)))
    whole = replace(
        files_under(tmp_path / "whole", root, meta, pretrain, None), matched_model=matched
    )
    run_evaluation(whole, TINY, seed=7, dpi=60)
    out = tmp_path / "networks.parquet"
    files = NetworkFiles(root, meta, out, pretrain_model=pretrain, matched_model=matched)
    rows = run_network_evaluation(files, TINY, seed=7)
    assert set(rows["method"]) == {"meta", "pretrain_finetune", "pretrain_matched_finetune"}
    study = pd.read_csv(whole.per_trajectory)
    study = study[study["method"].isin(set(rows["method"]))].reset_index(drop=True)
    written = pd.read_parquet(out)
    assert list(written.columns) == list(PER_TRAJECTORY_COLUMNS)
    np.testing.assert_allclose(written["rmse_rad"], study["rmse_rad"], rtol=1e-8)
    keys = ["trajectory", "method", "steps", "horizon_ms"]
    pd.testing.assert_frame_equal(written[keys], study[keys])


def test_the_walltime_matched_network_is_scored_alone_as_the_matched_one_is(
    evaluation_inputs, tmp_path
):
    """Rule walltime_evaluate: one network, scored exactly as the compute-matched baseline
    would be, under its own method."""
    root, _, pretrain, _ = evaluation_inputs
    alone = NetworkFiles(root, None, tmp_path / "w.parquet", walltime_model=pretrain)
    rows = run_network_evaluation(alone, TINY, seed=7)
    assert set(rows["method"]) == {"pretrain_walltime_finetune"}
    as_matched = run_network_evaluation(
        NetworkFiles(root, None, tmp_path / "m.parquet", matched_model=pretrain), TINY, seed=7
    )
    np.testing.assert_array_equal(rows["rmse_rad"], as_matched["rmse_rad"])
    with pytest.raises(ValueError, match=r"none\.parquet: no trained network"):
        run_network_evaluation(NetworkFiles(root, None, tmp_path / "none.parquet"), TINY, 7)
    assert not (tmp_path / "none.parquet").exists()


@pytest.mark.parametrize(
    ("network", "maml"),
    [
        (replace(SMALL, latent_dim=0), SMALL_MAML),  # no task encoder
        # Only the encoder adapts (an angle network: an untrained residual one's last
        # layer is zero, so z would not reach the forecast yet).
        (replace(SMALL, output="angle"), replace(SMALL_MAML, adapted=("encoder",))),
        (replace(SMALL, output="angle"), replace(SMALL_MAML, first_order=True)),
    ],
)
def test_every_ablated_network_is_scored_the_same_way(evaluation_inputs, tmp_path, network, maml):
    root, *_ = evaluation_inputs
    model = tmp_path / "ablated.pt"
    write_model_file(model, ModelFile.of(MAML(network, maml, seed=4)))
    rows = run_network_evaluation(NetworkFiles(root, model, tmp_path / "a.parquet"), TINY, seed=7)
    assert set(rows["method"]) == {"meta"} and np.isfinite(rows["rmse_rad"]).all()
    zero, adapted = (rows[rows["steps"] == s]["rmse_rad"].to_numpy() for s in (0, 2))
    assert not np.array_equal(zero, adapted)  # the adaptation steps change the forecasts


def test_the_headline_needs_every_baseline_but_the_compute_matched_one():
    rows = scores(0.005)
    assert "pretrain_matched_finetune" not in headline(rows, EvaluationSettings())["baselines"]
    with pytest.raises(ValueError, match="no scores of promp"):
        headline(rows[rows["method"] != "promp"], EvaluationSettings())
