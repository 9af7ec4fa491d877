"""The trained networks compared over training seeds (exoadapt.evaluation.seeds)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from exoadapt.errors import InputError
from exoadapt.evaluation.pipeline import run_fair_comparison, track_comparison
from exoadapt.evaluation.report import plot_meta_ablations
from exoadapt.evaluation.run import PER_TRAJECTORY_COLUMNS
from exoadapt.evaluation.seeds import (
    CROSSED_BOOTSTRAP,
    DEFAULT,
    POOLED,
    T_OVER_UNITS,
    ablation_comparison,
    crossed_bootstrap,
    fair_comparison,
)
from exoadapt.evaluation.settings import ADAPTED_METHODS, WALLTIME_METHOD, EvaluationSettings
from exoadapt.evaluation.statistics import mean_interval


def test_the_weighted_replicates_are_the_means_of_resampled_grids():
    grid = np.random.default_rng(0).normal(size=(3, 7))
    samples = 50
    fast = crossed_bootstrap(grid, samples, 0.9, np.random.default_rng(4))
    rng = np.random.default_rng(4)  # the same draws, averaged the slow way
    rows = rng.integers(0, 3, size=(samples, 3))
    columns = rng.integers(0, 7, size=(samples, 7))
    slow = [grid[r][:, c].mean() for r, c in zip(rows, columns, strict=True)]
    low, high = np.percentile(slow, [5.0, 95.0])
    assert fast.mean == pytest.approx(grid.mean())
    assert fast.low == pytest.approx(low) and fast.high == pytest.approx(high)


def test_seeds_that_disagree_widen_the_interval():
    units = np.random.default_rng(1).normal(size=20)
    agree = np.tile(units, (3, 1))
    disagree = agree + np.array([[-0.5], [0.0], [0.5]])
    narrow = crossed_bootstrap(agree, 4000, 0.95, np.random.default_rng(2))
    wide = crossed_bootstrap(disagree, 4000, 0.95, np.random.default_rng(2))
    assert narrow.low < units.mean() < narrow.high
    assert wide.high - wide.low > 1.5 * (narrow.high - narrow.low)
    with pytest.raises(ValueError, match="seeds x units"):
        crossed_bootstrap(np.zeros(4), 10, 0.95, np.random.default_rng(0))
    with pytest.raises(ValueError, match="non-finite"):
        crossed_bootstrap(np.array([[1.0, np.nan]]), 10, 0.95, np.random.default_rng(0))


def per_trajectory(seed_offset: float, baseline_gap: float) -> pd.DataFrame:
    """Three units of two arms each; meta's error per unit 0.01 rad + the seed's offset,
    every other network ``baseline_gap`` rad worse, at steps 0 and 5."""
    rows = []
    for u, unit in enumerate(("S01/wave", "S02/wave", "S03/wave")):
        for arm in ("right", "left"):
            for method in ADAPTED_METHODS:
                for steps in (0, 5):
                    error = 0.01 + 0.002 * u + seed_offset + (method != "meta") * baseline_gap
                    rows.append(
                        {
                            "trajectory": f"{unit}/{arm}",
                            "unit": unit,
                            "protocol": "unseen_task_unseen_user",
                            "task": "wave",
                            "performer": unit[:3],
                            "arm": arm,
                            "method": method,
                            "steps": steps,
                            "horizon_ms": 100,
                            "rmse_rad": error,
                        }
                    )
    return pd.DataFrame(rows, columns=list(PER_TRAJECTORY_COLUMNS))


def test_every_seed_and_the_pooled_rows_with_their_paired_differences():
    tables = {7: per_trajectory(0.0, 0.001), 8: per_trajectory(0.001, 0.001)}
    table = fair_comparison(tables, 0.95, 500, seed=3)
    # 2 steps x 3 methods x (2 seeds + pooled)
    assert len(table) == 2 * 3 * 3
    pooled = table[table["seed"] == POOLED]
    assert set(pooled["interval"]) == {CROSSED_BOOTSTRAP} and pooled["seeds"].eq(2).all()
    assert pooled["units"].eq(3).all()
    apart = table[table["seed"] != POOLED]
    assert set(apart["interval"]) == {T_OVER_UNITS} and set(apart["seed"]) == {"7", "8"}
    # Every other network is worse by exactly 0.001 rad in every seed and unit.
    others = table[table["method"] != "meta"]
    assert np.allclose(others["meta_minus_deg"], -np.degrees(0.001))
    assert np.allclose(others["meta_minus_high_deg"], -np.degrees(0.001))
    assert table.loc[table["method"] == "meta", "meta_minus_deg"].eq(0).all()
    # A seed's row is the study's own interval over units.
    row = apart[(apart["seed"] == "8") & (apart["method"] == "meta") & (apart["steps"] == 5)]
    expected = mean_interval(np.degrees([0.011, 0.013, 0.015]), 0.95)
    assert row["rmse_deg"].item() == pytest.approx(expected.mean)
    assert row["ci_low_deg"].item() == pytest.approx(expected.low)
    # In the methods' order, each seed's rows and then the pooled one.
    assert list(table["method"][:9:3]) == list(ADAPTED_METHODS)
    assert list(table["seed"][:3]) == ["7", "8", POOLED]
    again = fair_comparison(tables, 0.95, 500, seed=3)
    pd.testing.assert_frame_equal(table, again)  # one seed, one table


def test_a_seed_without_a_network_is_named():
    lacking = per_trajectory(0.0, 0.001)
    lacking = lacking[lacking["method"] != "pretrain_matched_finetune"]
    with pytest.raises(ValueError, match=r"training seed 9: no rows of \['pretrain_matched"):
        fair_comparison({9: lacking}, 0.95, 100, seed=0)


def test_the_rule_reads_the_study_table_and_the_seeds_tables(tmp_path):
    study = tmp_path / "per_trajectory.csv"
    per_trajectory(0.0, 0.002).to_csv(study, index=False)
    other = tmp_path / "networks.parquet"
    per_trajectory(0.003, 0.002).to_parquet(other)
    out = tmp_path / "fair_comparison.csv"
    table = run_fair_comparison(study, 1, {2: other}, out, 0.95, 200, seed=5)
    written = pd.read_csv(out, dtype={"seed": str})
    assert len(written) == len(table) and set(written["seed"]) == {"1", "2", POOLED}
    with pytest.raises(ValueError, match="given twice"):
        run_fair_comparison(study, 1, {1: other}, out, 0.95, 200, seed=5)
    broken = tmp_path / "broken.csv"
    broken.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match=r"broken\.csv.*no column"):
        run_fair_comparison(study, 1, {2: broken}, tmp_path / "x.csv", 0.95, 200, seed=5)
    assert not (tmp_path / "x.csv").exists()


def walltime_rows(seed_offset: float, gap: float) -> pd.DataFrame:
    """Rule walltime_evaluate's table: the wall-time-matched network alone, ``gap`` rad
    worse than meta-learning in every unit."""
    table = per_trajectory(seed_offset, gap)
    return table[table["method"] == "pretrain_finetune"].assign(method=WALLTIME_METHOD)


def test_the_wall_time_matched_baseline_joins_every_seed(tmp_path):
    study, other = tmp_path / "per_trajectory.csv", tmp_path / "networks.parquet"
    per_trajectory(0.0, 0.002).to_csv(study, index=False)
    per_trajectory(0.003, 0.002).to_parquet(other)
    walltime = {1: tmp_path / "w1.parquet", 2: tmp_path / "w2.parquet"}
    walltime_rows(0.0, 0.0005).to_parquet(walltime[1])
    walltime_rows(0.003, 0.0015).to_parquet(walltime[2])
    out = tmp_path / "fair_comparison.csv"
    table = run_fair_comparison(study, 1, {2: other}, out, 0.95, 200, 5, walltime)
    assert list(dict.fromkeys(table["method"])) == [*ADAPTED_METHODS, WALLTIME_METHOD]
    mine = table[(table["method"] == WALLTIME_METHOD) & (table["steps"] == 5)]
    by_seed = dict(zip(mine["seed"], mine["meta_minus_deg"], strict=True))
    assert by_seed["1"] == pytest.approx(-np.degrees(0.0005))
    assert by_seed[POOLED] == pytest.approx(-np.degrees(0.001))
    with pytest.raises(ValueError, match=r"wall-time-matched networks of seeds \[1\]"):
        run_fair_comparison(
            study, 1, {2: other}, tmp_path / "x.csv", 0.95, 200, 5, {1: walltime[1]}
        )
    assert not (tmp_path / "x.csv").exists()


def test_a_comparison_is_a_parent_mlflow_run_with_a_child_per_network(tmp_path):
    from exoadapt.tracking.runs import PARENT_TAG, Store
    from exoadapt.tracking.store import StoreLayout, initialise_store, write_store_record

    layout = StoreLayout(database=tmp_path / "mlflow.db", artifact_root=tmp_path / "artifacts")
    ready = tmp_path / "store.ready"
    write_store_record(initialise_store(layout, ["evaluation"]), ready)
    tables = {1: per_trajectory(0.0, 0.001), 2: per_trajectory(0.0005, 0.001)}
    ablations = ablation_comparison(
        tables, {"first_order": {1: meta_rows(0.002), 2: meta_rows(0.0045)}}, 0.95, 200, 1
    )
    out = tmp_path / "ablations.csv"
    ablations.to_csv(out, index=False)
    params = {"first_order": {"overrides": "maml.first_order=true"}}
    track_comparison(ready, "ablations", ablations, "ablation", "minus_default", params, [out])
    store = Store.from_sentinel(ready)
    runs = store.client().search_runs([store.experiment_id("evaluation")])
    by_name = {run.info.run_name: run for run in runs}
    assert set(by_name) == {"ablations", "ablations/default", "ablations/first_order"}
    parent = by_name["ablations"]
    child = by_name["ablations/first_order"]
    assert child.data.tags[PARENT_TAG] == parent.info.run_id
    assert child.data.params == {"overrides": "maml.first_order=true"}
    where = "unseen_task_unseen_user/100ms"
    assert child.data.metrics[f"minus_default_deg/{where}"] == pytest.approx(np.degrees(0.003))
    assert f"minus_default_low_deg/{where}" in child.data.metrics
    assert f"seed2/rmse_deg/{where}" in child.data.metrics
    history = store.client().get_metric_history(child.info.run_id, f"rmse_deg/{where}")
    assert sorted(m.step for m in history) == [0, 5]
    artifacts = [a.path for a in store.client().list_artifacts(parent.info.run_id)]
    assert artifacts == ["ablations.csv"]
    assert {run.info.status for run in runs} == {"FINISHED"}


def meta_rows(offset: float) -> pd.DataFrame:
    table = per_trajectory(offset, 0.001)
    return table[table["method"] == "meta"]


def test_each_ablation_is_compared_with_the_default_network_of_its_seed():
    default = {1: per_trajectory(0.0, 0.001), 2: per_trajectory(0.0005, 0.001)}
    # worse by 0.002 rad in seed 1, by 0.004 in seed 2: 0.003 on average
    ablated = {"first_order": {1: meta_rows(0.002), 2: meta_rows(0.0045)}}
    table = ablation_comparison(default, ablated, 0.95, 500, seed=1)
    assert set(table["ablation"]) == {DEFAULT, "first_order"}
    assert len(table) == 2 * 2 * 3  # steps x (default, ablation) x (2 seeds + pooled)
    mine = table[(table["ablation"] == "first_order") & (table["steps"] == 5)]
    by_seed = dict(zip(mine["seed"], mine["minus_default_deg"], strict=True))
    assert by_seed["1"] == pytest.approx(np.degrees(0.002))
    assert by_seed["2"] == pytest.approx(np.degrees(0.004))
    assert by_seed[POOLED] == pytest.approx(np.degrees(0.003))
    pooled = mine[mine["seed"] == POOLED].iloc[0]
    assert pooled["minus_default_low_deg"] < by_seed[POOLED] < pooled["minus_default_high_deg"]
    assert table.loc[table["ablation"] == DEFAULT, "minus_default_deg"].eq(0).all()
    with pytest.raises(ValueError, match=r"ablation first_order: trained with seeds \[1\]"):
        ablation_comparison(default, {"first_order": {1: meta_rows(0.0)}}, 0.95, 100, seed=1)


def test_the_figure_shows_every_network_against_meta_learning(tmp_path):
    tables = {1: per_trajectory(0.0, 0.001), 2: per_trajectory(0.0005, 0.002)}
    fair = fair_comparison(tables, 0.95, 200, seed=0)
    ablations = ablation_comparison(
        tables, {"inner_steps_1": {1: meta_rows(0.001), 2: meta_rows(0.001)}}, 0.95, 200, seed=0
    )
    settings = EvaluationSettings(headline_protocol="unseen_task_unseen_user")
    out = tmp_path / "meta_ablations.png"
    plot_meta_ablations(fair, ablations, settings, out, dpi=60)
    assert out.stat().st_size > 0
    with pytest.raises(ValueError, match="nothing to plot"):
        plot_meta_ablations(
            fair.iloc[0:0], ablations.iloc[0:0], settings, tmp_path / "x.png", dpi=60
        )
