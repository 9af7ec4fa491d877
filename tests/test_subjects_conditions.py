"""Conditions of the twin: each of TWIN_EFFECTS adds one modelled effect to the one before,
a condition changes only the twin and the protocol, the effects table pairs units, and an
ablation runs through the same runner on the same intended motions into its table."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pandas as pd
import pytest
from test_subjects import PROTOCOL, run_unit, unit_of

from exoadapt.control.telemetry import read_telemetry
from exoadapt.io import atomic_write_json
from exoadapt.subjects.ablation import (
    ablation_figure,
    ablation_table,
    ablation_tables,
    no_device_rows,
    read_rows,
)
from exoadapt.subjects.ablation import condition_rows as ablation_rows
from exoadapt.subjects.conditions import (
    ABLATION_ORDER,
    ABLATIONS,
    CONDITIONS,
    EFFECT_COLUMNS,
    TWIN_EFFECTS,
    condition_rows,
    effects_table,
    run_condition,
)
from exoadapt.subjects.physiology import METABOLIC, unit_physiology
from exoadapt.subjects.protocol import HardwareSetup, SessionProtocol
from exoadapt.subjects.sessions import read_json
from exoadapt.twin.parameters import read_twin

TWIN = read_twin()


def _state(condition):
    twin, protocol = condition.apply(TWIN, SessionProtocol())
    values = {(row["section"], row["name"]): row["value"] for row in twin.table()}
    return dataclasses.asdict(twin.model), values, dataclasses.asdict(protocol)


def test_each_effect_adds_one_thing_to_the_one_before_and_ends_at_the_study():
    states = [_state(condition) for condition in TWIN_EFFECTS]
    first_model, _, first_protocol = states[0]
    assert first_model["coupling"] == "rigid" and first_model["shoulder_motion"] == "vertical"
    assert not first_model["motor_noise"] and first_protocol["reference"] == "aligned"
    for before, after in itertools.pairwise(states):
        changed = [
            key
            for part in range(3)
            for key in set(before[part]) | set(after[part])
            if before[part].get(key) != after[part].get(key)
        ]
        assert 1 <= len(changed) <= 2, changed  # one effect (the reference: timing + horizon)
    # The last is the study's own twin and protocol.
    model, values, protocol = states[-1]
    assert model == dataclasses.asdict(TWIN.model)
    assert values == {(r["section"], r["name"]): r["value"] for r in TWIN.table()}
    assert protocol == dataclasses.asdict(SessionProtocol())
    assert list(CONDITIONS) == [c.name for c in TWIN_EFFECTS]


def _summary(condition, subject, error):
    values = dict.fromkeys(EFFECT_COLUMNS, error)
    return {
        "condition": {"name": condition},
        "subject": subject,
        "task": "ok_gesture",
        "per_arm": {"right": values},
    }


def test_the_effects_table_pairs_the_same_units_condition_after_condition():
    summaries = [
        _summary(name, subject, base + shift)
        for name, shift in [("idealised", 0.0), ("lead", 0.5)]
        for subject, base in [("S01", 1.0), ("S02", 2.0), ("S03", 3.0)]
    ]
    table = effects_table(condition_rows(summaries), [c.name for c in TWIN_EFFECTS])
    assert list(table["condition"]) == ["idealised", "lead"]
    assert table.loc[0, "rms_tracking_error_rad"] == pytest.approx(2.0)
    lead = table.loc[1]
    # Paired: every unit moved by exactly 0.5, so the change's interval is a point.
    assert lead["rms_tracking_error_rad_change"] == pytest.approx(0.5)
    assert lead["rms_tracking_error_rad_change_ci_low"] == pytest.approx(0.5)
    assert lead["rms_tracking_error_rad_change_ci_high"] == pytest.approx(0.5)
    assert lead["rms_tracking_error_rad_ci_low"] < 2.5 < lead["rms_tracking_error_rad_ci_high"]
    assert np.isnan(table.loc[0].get("rms_tracking_error_rad_change", np.nan))
    assert isinstance(table, pd.DataFrame) and (table["units"] == 3).all()


def test_an_ablation_runs_through_the_same_runner_and_makes_its_table(
    catalogue, tmp_path, upstream
):
    """One unit: the study's trials and baseline, then each ablation on the same intended
    motions, its physiology, and the table of the conditions."""
    unit = unit_of(catalogue, "S01", "ok_gesture")
    root = tmp_path / "study"
    atomic_write_json(root / "summary.json", run_unit(unit, root, upstream))
    unit_physiology(unit, PROTOCOL, root / "trials", root / "unassisted", root / "physiology")
    _, dataset = upstream
    models = {"right": root / "adapted" / "right.pt"}
    ablations = []
    for condition in ABLATIONS:
        if condition.name not in ("gravity_only", "constant_velocity"):
            continue  # the others differ only in their predictor: the same code path
        out = tmp_path / condition.name
        result = run_condition(
            unit, out, condition, PROTOCOL, HardwareSetup(), models, dataset, TWIN,
            root / "unassisted",
        )  # fmt: skip
        _, protocol = condition.apply(TWIN, PROTOCOL)
        unit_physiology(unit, protocol, out / "trials", root / "unassisted", out / "physiology")
        ablations.append((condition.name, out))
        trials = result["per_arm"]["right"]["trials"]
        assert all(t["stop_reason"] == "end_of_session" for t in trials)
        telemetry = read_telemetry(out / "trials" / "right" / "assisted_1" / "telemetry")
        assert bool((telemetry["command_kp"] == 0).all()) is (condition.name == "gravity_only")
    # The same intended motions: every condition's wearer meant the same thing.
    intents = [
        pd.read_parquet(folder / "trials" / "right" / "assisted_1" / "human.parquet")
        for folder in [root, *(out for _, out in ablations)]
    ]
    for intent in intents[1:]:
        np.testing.assert_array_equal(intent["q_intended"], intents[0]["q_intended"])
    study = [(root / "summary.json", root / "physiology" / "physiology.json")]
    table = ablation_table(read_rows(study, ablations, read_json), ABLATION_ORDER)
    assert list(dict.fromkeys(table["condition"])) == [
        "no_device", "gravity_only", "constant_velocity", "meta_learned"
    ]  # fmt: skip
    torque = table[table["measure"] == "human_rms_torque_nm"].set_index("condition")
    assert np.isnan(torque.loc["gravity_only", "minus_gravity_only"])
    assert torque.loc["meta_learned", "minus_gravity_only"] == pytest.approx(
        torque.loc["meta_learned", "mean"] - torque.loc["gravity_only", "mean"]
    )
    tracking = table[table["measure"] == "tracking_error_rad"].set_index("condition")
    assert np.isnan(tracking.loc["no_device", "mean"])
    stops = table[table["measure"] == "early_stop_fraction"].set_index("condition")
    assert (stops.drop(index="no_device")["mean"] == 0).all()  # every trial ran to its end
    assert np.isnan(stops.loc["no_device", "mean"])


def _unit_files(stop_reasons, subject="S01"):
    """A powered unit's summary and physiology with one arm's trials ending as given."""
    trials = [{"trial": "familiarisation_1", "scored": False, "stop_reason": "end_of_session"}]
    trials += [
        {"trial": f"assisted_{i}", "scored": True, "stop_reason": reason}
        for i, reason in enumerate(stop_reasons, start=1)
    ]
    arm = {
        "rms_tracking_error_rad": 0.01,
        "rms_forecast_error_rad": 0.001,
        "human_rms_torque_nm": 2.0,
        "unassisted_rms_torque_nm": 3.0,
        "trials": trials,
    }
    summary = {"subject": subject, "task": "ok_gesture", "per_arm": {"right": arm}}
    measures = {
        name: {"assisted": 0.1, "unassisted": 0.2} for name in ("semg_BRD", "semg_TRI", METABOLIC)
    }
    return summary, {"per_arm": {"right": {"measures": measures}}}


def test_the_ablation_table_counts_the_scored_trials_a_safety_stop_ended():
    summary, physiology = _unit_files(["end_of_session", "position_out_of_range"])
    (row,) = ablation_rows("constant_velocity", summary, physiology)
    assert row["early_stop_fraction"] == 0.5  # the unscored familiarisation is not counted


def test_the_fair_comparison_leaves_out_every_unit_a_condition_stopped_early():
    rows = []
    for subject, reasons in (("S01", ["end_of_session"]), ("S02", ["position_out_of_range"])):
        rows += no_device_rows(*_unit_files(["end_of_session"], subject))
        rows += ablation_rows("meta_learned", *_unit_files(["end_of_session"], subject))
        rows += ablation_rows("gravity_only", *_unit_files(reasons, subject))
    tables = ablation_tables(pd.DataFrame(rows), ABLATION_ORDER)
    torque = tables[tables["measure"] == "human_rms_torque_nm"]
    assert torque.groupby("units_set")["units"].max().to_dict() == {"all": 2, "completed": 1}
    # S02 goes for every condition, not only for the one that stopped.
    completed = torque[torque["units_set"] == "completed"].set_index("condition")
    assert (completed["units"] == 1).all()
    figure = ablation_figure(tables, "test")  # drawn from the completed units, and says so
    assert "the 1 of 2 units" in figure.texts[0].get_text()
