"""What a subject's sessions on a task came to (``results/subjects/{subject}/{task}/
summary.json``), and the study's table over subjects and tasks.

Tracking error, two ways. The paper's measure (``rms_tracking_error_rad``): the RMS over
a trial of the reference the controller tracked (the adapted model's prediction, as the
reference timing put it in force) minus the motor's measured angle, over the cycles the
loop ran (``status == "run"``) with a reference; for a session decoded from a real
recording, the commanded position minus the measured one while tracking. The forecast
error (``rms_forecast_error_rad``): each forecast against the angle the motor measured at
the time the forecast was meant for (the twin's and the runner's sessions; not in a decoded
recording, which carries no forecasts). The unit's values are means over its arms' scored
(assisted) trials.

Effort (the twin): the wearer's elbow torque, RMS over the trial; its change in percent
against the same intended motion performed without the device (the unassisted baseline,
paired trial by trial; negative: the device took work off the wearer), averaged.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from exoadapt.control.recorded import replies_tracking_error_rad
from exoadapt.control.runner import SessionPaths
from exoadapt.control.telemetry import read_telemetry
from exoadapt.subjects.protocol import SessionProtocol, StudyUnit
from exoadapt.subjects.recorded import RECORDED_TABLE
from exoadapt.subjects.sessions import HUMAN_FILE, during_session, read_json
from exoadapt.twin.wearer import Effort


def tracking_error_rad(telemetry: pd.DataFrame) -> float:
    run = telemetry[telemetry["status"] == "run"]
    error = (run["q_reference"] - run["q"]).to_numpy(float)
    error = error[np.isfinite(error)]
    return float(np.sqrt(np.mean(error**2))) if error.size else float("nan")


def forecast_error_rad(telemetry: pd.DataFrame) -> float:
    """RMS of each forecast minus the measured angle at its target time (interpolated
    between the cycles around it); forecasts meant for after the last measurement are left
    out."""
    if "forecast" not in telemetry.columns:
        return float("nan")
    run = telemetry[(telemetry["status"] == "run") & np.isfinite(telemetry["q"])]
    made = telemetry[np.isfinite(telemetry["forecast"])]
    t, q = run["t"].to_numpy(float), run["q"].to_numpy(float)
    target = made["forecast_target_t"].to_numpy(float)
    inside = (target >= t[0]) & (target <= t[-1]) if t.size else np.zeros(0, bool)
    if not inside.any():
        return float("nan")
    error = made["forecast"].to_numpy(float)[inside] - np.interp(target[inside], t, q)
    return float(np.sqrt(np.mean(error**2)))


def _effort(folder: Path) -> dict | None:
    path = folder / HUMAN_FILE
    if not path.is_file():
        return None
    effort = Effort.of(during_session(pd.read_parquet(path), folder))
    return {
        "human_rms_torque_nm": effort.rms_torque_nm,
        "human_mean_abs_torque_nm": effort.mean_abs_torque_nm,
        "human_impulse_nm_s": effort.impulse_nm_s,
        "intent_error_rad": effort.rms_intent_error_rad,
    }


def trial_metrics(folder: Path, label: str, scored: bool) -> dict:
    """One trial: a session the runner wrote, or one decoded from a real recording."""
    session = read_json(SessionPaths(folder).summary)
    recorded = folder / RECORDED_TABLE
    forecast = float("nan")
    if recorded.is_file():
        error = replies_tracking_error_rad(pd.read_parquet(recorded))
    else:
        telemetry = read_telemetry(SessionPaths(folder).telemetry)
        error = tracking_error_rad(telemetry)
        forecast = forecast_error_rad(telemetry)
    return {
        "trial": label,
        "scored": scored,
        "stop_reason": session["stop_reason"],
        "duration_s": session["stop_time_s"],
        "rms_tracking_error_rad": error,
        "rms_forecast_error_rad": forecast,
        **(_effort(folder) or {}),
    }


def _mean(values: Iterable[float]) -> float:
    array = np.asarray([v for v in values if v is not None], dtype=float)
    return float(np.mean(array)) if array.size else float("nan")


def unit_summary(
    unit: StudyUnit,
    trials_dir: Path,
    unassisted_dir: Path | None,
    protocol: SessionProtocol,
    simulated: bool,
) -> dict:
    per_arm: dict[str, dict] = {}
    for arm in unit.arms:
        trials = [
            trial_metrics(trials_dir / arm / label, label, scored)
            for label, scored in protocol.trial_labels()
        ]
        scored = [t for t in trials if t["scored"]]
        arm_summary: dict = {
            "rms_tracking_error_rad": _mean(t["rms_tracking_error_rad"] for t in scored),
            "rms_forecast_error_rad": _mean(t["rms_forecast_error_rad"] for t in scored),
            "trials": trials,
        }
        if simulated:
            arm_summary["human_rms_torque_nm"] = _mean(t.get("human_rms_torque_nm") for t in scored)
            if unassisted_dir is not None:
                # Paired: each scored trial against the same intended motion without the device.
                changes, baselines = [], []
                for trial in scored:
                    baseline = _effort(unassisted_dir / arm / trial["trial"])
                    if baseline is None or trial.get("human_rms_torque_nm") is None:
                        continue
                    trial["unassisted_rms_torque_nm"] = baseline["human_rms_torque_nm"]
                    trial["effort_change_pct"] = 100.0 * (
                        trial["human_rms_torque_nm"] / baseline["human_rms_torque_nm"] - 1
                    )
                    changes.append(trial["effort_change_pct"])
                    baselines.append(baseline["human_rms_torque_nm"])
                arm_summary["unassisted_rms_torque_nm"] = _mean(baselines)
                arm_summary["effort_change_pct"] = _mean(changes)
        per_arm[arm] = arm_summary
    scored_errors = [
        t["rms_tracking_error_rad"]
        for arm in per_arm.values()
        for t in arm["trials"]
        if t["scored"]
    ]
    return {
        "subject": unit.person.id,
        "task": unit.task.id,
        "task_index": unit.task.evaluation.index if unit.task.evaluation else None,
        "arms": list(unit.arms),
        "simulated": simulated,
        "rms_tracking_error_rad": _mean(scored_errors),
        "rms_tracking_error_rad_per_trial": scored_errors,
        "rms_forecast_error_rad": _mean(arm["rms_forecast_error_rad"] for arm in per_arm.values()),
        "per_arm": per_arm,
        "protocol": {
            "assisted_trials": protocol.assisted_trials,
            "familiarisation_trials": protocol.familiarisation_trials,
            "trial_duration_s": protocol.trial_duration_s,
            "rate_hz": protocol.rate_hz,
            "kp": protocol.kp,
            "kd": protocol.kd,
            "horizon_steps": protocol.horizon_steps,
            "reference": protocol.reference,
            "predictor": protocol.predictor,
            "gravity_support": protocol.gravity_support,
        },
    }


def study_table(summaries: Iterable[dict]) -> pd.DataFrame:
    """One row per subject, task and arm."""
    rows = []
    for summary in summaries:
        for arm, values in summary["per_arm"].items():
            rows.append(
                {
                    "subject": summary["subject"],
                    "task": summary["task"],
                    "task_index": summary["task_index"],
                    "arm": arm,
                    "simulated": summary["simulated"],
                    "rms_tracking_error_rad": values["rms_tracking_error_rad"],
                    "rms_forecast_error_rad": values.get("rms_forecast_error_rad", np.nan),
                    "human_rms_torque_nm": values.get("human_rms_torque_nm", np.nan),
                    "unassisted_rms_torque_nm": values.get("unassisted_rms_torque_nm", np.nan),
                    "effort_change_pct": values.get("effort_change_pct", np.nan),
                }
            )
    return pd.DataFrame(rows)


def per_task(table: pd.DataFrame) -> pd.DataFrame:
    """Mean (and range) of the tracking error and the effort change per task."""
    grouped = table.groupby(["task_index", "task"], sort=True)
    return grouped.agg(
        rms_tracking_error_rad=("rms_tracking_error_rad", "mean"),
        rms_tracking_error_rad_min=("rms_tracking_error_rad", "min"),
        rms_tracking_error_rad_max=("rms_tracking_error_rad", "max"),
        rms_forecast_error_rad=("rms_forecast_error_rad", "mean"),
        effort_change_pct=("effort_change_pct", "mean"),
        units=("subject", "nunique"),
    ).reset_index()
