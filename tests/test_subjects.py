"""A subject's experiment on the twin: the demonstration, adaptation on it, the trials
through the runner, the paired baseline and the summary, with a tiny model."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from exoadapt.anthropometry import subject_profile
from exoadapt.control.prediction import NetworkPredictor
from exoadapt.control.telemetry import read_telemetry
from exoadapt.dataset.windows import Normalisation
from exoadapt.errors import InputError
from exoadapt.meta.checkpoint import read_model_file
from exoadapt.model.rollout import VelocityRule, rollout
from exoadapt.retarget.contract import read_elbow_table
from exoadapt.subjects.adaptation import adapt_to_demonstration, read_policy_features
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol, StudyUnit
from exoadapt.subjects.sessions import (
    DEMO_TABLE,
    read_json,
    run_demonstration,
    run_trials,
    run_unassisted,
)
from exoadapt.subjects.summary import per_task, study_table, unit_summary
from exoadapt.twin.parameters import read_twin

RATE_HZ = 100.0
TWIN = read_twin()
NORMALISATION = Normalisation(q_mean=1.0, q_std=0.5, dq_mean=0.0, dq_std=0.7)
PROTOCOL = SessionProtocol(
    trial_duration_s=3.0, familiarisation_trials=1, assisted_trials=2, horizon_steps=5
)


def unit_of(catalogue, subject, task, seed=5):
    person, chosen = catalogue.cohort[subject], catalogue.tasks[task]
    return StudyUnit.of(subject_profile(person, (chosen,)), chosen, seed)


def run_unit(unit, root, upstream):
    model, dataset = upstream
    hardware = HardwareSetup()
    run_demonstration(unit, root / "demo", PROTOCOL, hardware, RATE_HZ, TWIN)
    models = {}
    for arm in unit.arms:
        models[arm] = root / "adapted" / f"{arm}.pt"
        models[arm].parent.mkdir(parents=True, exist_ok=True)
        adapt_to_demonstration(
            model, dataset, root / "demo" / DEMO_TABLE, arm, models[arm], root / f"{arm}.npz"
        )
    run_trials(unit, root / "trials", PROTOCOL, hardware, models, dataset, TWIN)
    run_unassisted(unit, root / "unassisted", PROTOCOL, hardware, TWIN)
    return unit_summary(unit, root / "trials", root / "unassisted", PROTOCOL, simulated=True)


def test_a_bilateral_task_runs_every_session_and_reruns_identically(catalogue, tmp_path, upstream):
    unit = unit_of(catalogue, "S02", "carry_water_pack_6kg")
    summary = run_unit(unit, tmp_path / "first", upstream)
    again = run_unit(unit, tmp_path / "second", upstream)
    assert summary == again  # one seed, lockstep timing: the same numbers
    for arm in ("right", "left"):  # and the same policy feature files, byte for byte
        first_features = (tmp_path / "first" / f"{arm}.npz").read_bytes()
        assert first_features == (tmp_path / "second" / f"{arm}.npz").read_bytes()
    assert summary["arms"] == ["right", "left"]
    assert len(summary["rms_tracking_error_rad_per_trial"]) == 2 * PROTOCOL.assisted_trials
    assert summary["rms_tracking_error_rad"] == pytest.approx(
        np.mean(summary["rms_tracking_error_rad_per_trial"])
    )
    for arm in ("right", "left"):
        trials = summary["per_arm"][arm]["trials"]
        assert [t["trial"] for t in trials] == ["familiarisation_1", "assisted_1", "assisted_2"]
        assert all(t["stop_reason"] == "end_of_session" for t in trials)
        assert all(0 < t["rms_tracking_error_rad"] < 0.2 for t in trials)
        assert np.isfinite(summary["per_arm"][arm]["effort_change_pct"])
        # Each session kept its telemetry, its CAN log and the wearer's torque.
        folder = tmp_path / "first" / "trials" / arm / "assisted_2"
        assert (folder / "can.log").stat().st_size > 0 and (folder / "human.parquet").is_file()
        telemetry = read_telemetry(folder / "telemetry")
        assert telemetry["command_kp"].max() == pytest.approx(PROTOCOL.kp, abs=0.05)
    # The demonstration was unpowered and recorded both arms at the dataset's rate.
    demo = read_elbow_table(tmp_path / "first" / "demo" / DEMO_TABLE)
    assert np.allclose(np.diff(demo["t"]), 1 / RATE_HZ)
    assert np.isfinite(demo[["elbow_right_rad", "elbow_left_rad"]].to_numpy()).all()
    commands = read_telemetry(tmp_path / "first" / "demo" / "right" / "telemetry")
    assert (commands["command_kp"] == 0).all() and (commands["command_torque"] == 0).all()


def test_the_adapted_model_predicts_as_the_predictor_adapted_at_start_up(
    catalogue, tmp_path, upstream
):
    model, dataset = upstream
    unit = unit_of(catalogue, "S01", "ok_gesture")
    run_demonstration(unit, tmp_path / "demo", PROTOCOL, HardwareSetup(), RATE_HZ, TWIN)
    demo = read_elbow_table(tmp_path / "demo" / DEMO_TABLE)
    assert demo["elbow_left_rad"].isna().all()  # a one-arm task: the left arm not recorded
    adapted, features = tmp_path / "right.pt", tmp_path / "right.npz"
    adapt_to_demonstration(
        model, dataset, tmp_path / "demo" / DEMO_TABLE, "right", adapted, features
    )
    q = demo["elbow_right_rad"].to_numpy()
    fresh = NetworkPredictor(read_model_file(model), NORMALISATION, RATE_HZ, demonstration_q=q)
    loaded = NetworkPredictor(read_model_file(adapted), NORMALISATION, RATE_HZ)
    times = np.arange(40) / RATE_HZ
    assert loaded.predict(times, q[:40], q[:40]) == pytest.approx(
        fresh.predict(times, q[:40], q[:40]), abs=1e-6
    )
    values = read_policy_features(features)
    meta = read_model_file(model).network()
    count = sum(p.numel() for p in meta.parameters())
    assert values["parameter_change"].shape == (count,)
    assert np.linalg.norm(values["parameter_change"]) > 0
    np.testing.assert_allclose(values["encoder_mean"], fresh.z.numpy(), rtol=1e-6)
    (tmp_path / "bad.npz").write_bytes(b"not an archive")
    with pytest.raises(InputError, match=r"bad\.npz"):
        read_policy_features(tmp_path / "bad.npz")


def test_a_forecast_several_steps_ahead_is_the_networks_own_rollout(upstream):
    model_path, _ = upstream
    model = read_model_file(model_path)
    predictor = NetworkPredictor(model, NORMALISATION, RATE_HZ, horizon_steps=7)
    assert predictor.horizon_s == pytest.approx(0.07)
    times = np.arange(30) / RATE_HZ
    q = 1.0 + 0.4 * np.sin(2 * np.pi * 0.7 * times)
    window = torch.from_numpy(predictor.window_features(times, q)).unsqueeze(0)
    network = model.network()
    with torch.no_grad():
        angles = rollout(
            lambda x: network.predictor(x, predictor.z.expand(len(x), -1)),
            window,
            7,
            VelocityRule.of(NORMALISATION, RATE_HZ),
        )
    expected = float(NORMALISATION.angle_rad(float(angles[0, -1])))
    assert predictor.predict(times, q, q) == pytest.approx(expected, abs=1e-5)
    with pytest.raises(ValueError, match="horizon_steps"):
        NetworkPredictor(model, NORMALISATION, RATE_HZ, horizon_steps=0)


def test_the_study_table_has_a_row_per_arm_and_a_mean_per_task():
    summaries = [
        {
            "subject": subject,
            "task": "carry",
            "task_index": 2,
            "simulated": True,
            "per_arm": {
                arm: {"rms_tracking_error_rad": error, "effort_change_pct": -10.0}
                for arm in ("right", "left")
            },
        }
        for subject, error in (("S01", 0.01), ("S02", 0.03))
    ]
    table = study_table(summaries)
    assert len(table) == 4
    tasks = per_task(table)
    assert tasks.loc[0, "rms_tracking_error_rad"] == pytest.approx(0.02)
    assert tasks.loc[0, "rms_tracking_error_rad_max"] == pytest.approx(0.03)
    assert tasks.loc[0, "units"] == 2


def test_rig_style_sessions_are_recorded_first_and_a_rerun_runs_only_what_is_missing(
    catalogue, tmp_path, upstream, monkeypatch
):
    """The raw folder (the twin standing in for the rig): an e-stop in the second trial
    fails the unit once that trial is recorded, the first trial's files untouched; the
    rerun imports the first, keeps the stopped attempt aside, runs the rest, and the
    outputs equal an uninterrupted run's."""
    from exoadapt.control.safety import EStop
    from exoadapt.subjects import sessions

    model, dataset = upstream
    unit = unit_of(catalogue, "S01", "ok_gesture")
    demo = tmp_path / "demo"
    run_demonstration(unit, demo, PROTOCOL, HardwareSetup(), RATE_HZ, TWIN)
    models = {"right": tmp_path / "right.pt"}
    adapt_to_demonstration(
        model, dataset, demo / DEMO_TABLE, "right", models["right"], tmp_path / "right.npz"
    )
    rig = HardwareSetup(raw_sessions=tmp_path / "rig", raw_sessions_on_twin=True)
    raw = rig.raw_unit("S01", "ok_gesture")
    assert raw == tmp_path / "rig" / "S01" / "ok_gesture"

    real_run_session = sessions.run_session

    def stopped_in_assisted_1(request, **kwargs):
        if request.out.name == "assisted_1":
            estop = EStop()
            estop.trigger("the operator")
            return real_run_session(request, estop=estop, **kwargs)
        return real_run_session(request, **kwargs)

    monkeypatch.setattr(sessions, "run_session", stopped_in_assisted_1)
    with pytest.raises(RuntimeError, match=r"assisted_1: the session stopped early \(estop"):
        run_trials(unit, tmp_path / "failed", PROTOCOL, rig, models, dataset, TWIN, raw=raw)
    first = raw / "right" / "familiarisation_1"
    recorded = {p: p.stat().st_mtime_ns for p in first.rglob("*") if p.is_file()}
    assert (first / "summary.json") in recorded and (first / "human.parquet") in recorded
    assert (raw / "right" / "assisted_1" / "summary.json").is_file()  # the stop, recorded
    assert not (raw / "right" / "assisted_2").exists()  # nothing ran after it

    monkeypatch.setattr(sessions, "run_session", real_run_session)
    out = tmp_path / "rerun"
    outcomes = run_trials(unit, out, PROTOCOL, rig, models, dataset, TWIN, raw=raw)
    assert [o.imported is not None for o in outcomes["right"]] == [True, False, False]
    assert {p: p.stat().st_mtime_ns for p in recorded} == recorded  # imported, not run
    aside = read_json(raw / "right" / "assisted_1.attempt-1" / "summary.json")
    assert aside["stop_reason"] == "estop"  # the stopped attempt, kept

    straight = tmp_path / "straight"
    run_trials(unit, straight, PROTOCOL, HardwareSetup(), models, dataset, TWIN)
    for label in ("familiarisation_1", "assisted_1", "assisted_2"):
        mine = read_telemetry(out / "right" / label / "telemetry")
        theirs = read_telemetry(straight / "right" / label / "telemetry")
        columns = [c for c in mine.columns if c not in ("wall_time", "compute_s")]
        pd.testing.assert_frame_equal(mine[columns], theirs[columns])
    assert read_json(out / "right" / "assistance.json") == read_json(
        straight / "right" / "assistance.json"
    )
