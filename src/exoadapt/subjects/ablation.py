"""The ablation table: does the learned prediction matter? Six conditions through the same
runner and the same wearer, paired on the same intended motions per subject, task and arm
(``exoadapt.subjects.conditions``): no device (the study's unassisted baseline), gravity
compensation alone, zero-order hold, constant velocity, pretrain + fine-tune, and the
study's meta-learned trials.

Per condition and measure: the mean over units (subject, task and arm) with a Student-t
95 % interval, and the paired differences against gravity-only and against meta-learned
(condition minus the other, the same units) with theirs. Measures: the tracking error as
the paper defines it and the forecast error (rad; none without a device or a reference),
the wearer's RMS elbow torque, the brachioradialis and triceps sEMG levels (MVC fractions)
and the elbow muscles' metabolic power, each the mean over the scored trials; and the
fraction of scored trials a safety stop ended early. Such a trial is scored over the time it
ran, so a condition that stops often is compared on shorter trials; the table therefore
comes twice (column ``units_set``): over every unit (``all``) and over the units on which
every condition's scored trials ran to their end (``completed``), the fair comparison.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from exoadapt.control.session import END_OF_SESSION
from exoadapt.subjects.physiology import METABOLIC

MEASURES: Mapping[str, str] = {
    "tracking_error_rad": "rad",
    "forecast_error_rad": "rad",
    "human_rms_torque_nm": "N m",
    "semg_BRD": "MVC fraction",
    "semg_TRI": "MVC fraction",
    "metabolic_w": "W",
}
# The table also says how often a condition's trials ended early (the figure does not).
TABLE_MEASURES: Mapping[str, str] = {**MEASURES, "early_stop_fraction": "fraction of trials"}
UNIT_KEYS = ("subject", "task", "arm")
REFERENCES = ("gravity_only", "meta_learned")


def condition_rows(condition: str, summary: dict, physiology: dict) -> list[dict]:
    """One row per arm of a unit under a powered condition: its trials' summary
    (``unit_summary``) and physiology (``unit_physiology``)."""
    rows = []
    for arm, values in summary["per_arm"].items():
        measures = physiology["per_arm"][arm]["measures"]
        scored = [trial for trial in values["trials"] if trial["scored"]]
        stopped = sum(trial["stop_reason"] != END_OF_SESSION for trial in scored)
        rows.append(
            {
                "condition": condition,
                "subject": summary["subject"],
                "task": summary["task"],
                "arm": arm,
                "tracking_error_rad": values["rms_tracking_error_rad"],
                "forecast_error_rad": values.get("rms_forecast_error_rad", np.nan),
                "human_rms_torque_nm": values["human_rms_torque_nm"],
                "semg_BRD": measures["semg_BRD"]["assisted"],
                "semg_TRI": measures["semg_TRI"]["assisted"],
                "metabolic_w": measures[METABOLIC]["assisted"],
                "early_stop_fraction": stopped / len(scored) if scored else np.nan,
            }
        )
    return rows


def no_device_rows(summary: dict, physiology: dict) -> list[dict]:
    """The same units without the device: the unassisted pairs of the study's trials."""
    rows = []
    for arm, values in summary["per_arm"].items():
        measures = physiology["per_arm"][arm]["measures"]
        rows.append(
            {
                "condition": "no_device",
                "subject": summary["subject"],
                "task": summary["task"],
                "arm": arm,
                "tracking_error_rad": np.nan,
                "forecast_error_rad": np.nan,
                "human_rms_torque_nm": values["unassisted_rms_torque_nm"],
                "semg_BRD": measures["semg_BRD"]["unassisted"],
                "semg_TRI": measures["semg_TRI"]["unassisted"],
                "metabolic_w": measures[METABOLIC]["unassisted"],
                "early_stop_fraction": np.nan,
            }
        )
    return rows


def _mean_interval(values: np.ndarray) -> tuple[float, float, float, int]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    mean = float(values.mean())
    if values.size < 2:
        return mean, float("nan"), float("nan"), 1
    half = float(stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / np.sqrt(values.size))
    return mean, mean - half, mean + half, int(values.size)


def ablation_table(rows: pd.DataFrame, order: Iterable[str]) -> pd.DataFrame:
    """Long format: one row per condition and measure (see the module's docstring)."""
    indexed = {
        name: group.set_index(list(UNIT_KEYS)).sort_index()
        for name, group in rows.groupby("condition", sort=False)
    }
    table = []
    for condition in order:
        if condition not in indexed:
            continue
        current = indexed[condition]
        for measure, unit in TABLE_MEASURES.items():
            mean, low, high, units = _mean_interval(current[measure].to_numpy(float))
            row = {
                "condition": condition,
                "measure": measure,
                "unit": unit,
                "mean": mean,
                "ci_low": low,
                "ci_high": high,
                "units": units,
            }
            for reference in REFERENCES:
                difference = float("nan"), float("nan"), float("nan"), 0
                if reference in indexed and reference != condition:
                    other = indexed[reference][measure].reindex(current.index)
                    difference = _mean_interval((current[measure] - other).to_numpy(float))
                row[f"minus_{reference}"] = difference[0]
                row[f"minus_{reference}_ci_low"] = difference[1]
                row[f"minus_{reference}_ci_high"] = difference[2]
            table.append(row)
    return pd.DataFrame(table)


def completed_units(rows: pd.DataFrame) -> pd.DataFrame:
    """``rows`` without the units (subject, task, arm) on which any condition's scored
    trial ended early."""
    stopped = rows.groupby(list(UNIT_KEYS))["early_stop_fraction"].max() > 0
    keep = ~rows.set_index(list(UNIT_KEYS)).index.isin(stopped[stopped].index)
    return rows[keep].reset_index(drop=True)


def ablation_tables(rows: pd.DataFrame, order: Iterable[str]) -> pd.DataFrame:
    """The table over every unit, then over the completed ones (column ``units_set``)."""
    tables = []
    for name, subset in (("all", rows), ("completed", completed_units(rows))):
        table = ablation_table(subset, order)
        table.insert(0, "units_set", name)
        tables.append(table)
    return pd.concat(tables, ignore_index=True)


def read_rows(
    study: Iterable[tuple[Path, Path]],
    ablations: Iterable[tuple[str, Path]],
    read_json,
) -> pd.DataFrame:
    """Every unit's rows: ``study`` the (summary.json, physiology.json) of each unit's
    study (meta-learned and no device), ``ablations`` (condition, folder) of each unit's
    ablation runs (``summary.json`` and ``physiology/physiology.json`` inside)."""
    rows: list[dict] = []
    for summary_path, physiology_path in study:
        summary, physiology = read_json(summary_path), read_json(physiology_path)
        rows += no_device_rows(summary, physiology)
        rows += condition_rows("meta_learned", summary, physiology)
    for condition, folder in ablations:
        folder = Path(folder)
        rows += condition_rows(
            condition,
            read_json(folder / "summary.json"),
            read_json(folder / "physiology" / "physiology.json"),
        )
    return pd.DataFrame(rows)


LABELS = {
    "no_device": "no device",
    "gravity_only": "gravity only",
    "zero_order_hold": "zero-order hold",
    "constant_velocity": "constant velocity",
    "pretrain_finetune": "pretrain + fine-tune",
    "meta_learned": "meta-learned",
}
TITLES = {
    "tracking_error_rad": "tracking error (reference - measured), rad",
    "forecast_error_rad": "forecast error, rad",
    "human_rms_torque_nm": "wearer's RMS elbow torque, N m",
    "semg_BRD": "brachioradialis sEMG, MVC",
    "semg_TRI": "triceps sEMG, MVC",
    "metabolic_w": "elbow muscles' metabolic power, W",
}


def ablation_figure(tables: pd.DataFrame, note: str):
    """One panel per measure: each condition's mean with its 95 % interval over the
    completed units (``ablation_tables``: the fair comparison)."""
    import matplotlib.pyplot as plt

    from exoadapt.analysis.style import STYLE

    table = tables[tables["units_set"] == "completed"]
    counts = tables.groupby("units_set")["units"].max()
    completed, every = int(counts["completed"]), int(counts["all"])
    with plt.rc_context(STYLE):
        figure, axes = plt.subplots(2, 3, figsize=(9.0, 5.2))
        for axis, measure in zip(axes.flat, MEASURES, strict=True):
            rows = table[table["measure"] == measure]
            rows = rows[np.isfinite(rows["mean"].to_numpy(float))]
            positions = np.arange(len(rows))
            error = np.vstack(
                [rows["mean"] - rows["ci_low"], rows["ci_high"] - rows["mean"]]
            ).astype(float)
            colours = [
                "0.6" if c in ("no_device", "gravity_only") else "C0" for c in rows["condition"]
            ]
            colours = [
                "C2" if c == "meta_learned" else colour
                for c, colour in zip(rows["condition"], colours, strict=True)
            ]
            axis.bar(positions, rows["mean"], yerr=np.nan_to_num(error), color=colours, capsize=2)
            axis.set_xticks(
                positions, [LABELS[c] for c in rows["condition"]], rotation=35, ha="right"
            )
            axis.set_title(TITLES[measure])
        figure.suptitle(
            f"Ablations, mean and 95 % interval over the {completed} of {every} units (subject,"
            f" task, arm)\non which every condition's trials ran to their end ({note})"
        )
        figure.tight_layout()
    return figure
