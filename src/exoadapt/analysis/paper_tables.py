"""The paper's numbers, Table 1 (brachioradialis sEMG) and the paper-vs-project comparison.

Inputs are the study's tables as loaded frames:

- ``study``: ``results/subjects/summary.csv``, one row per subject, task and arm
  (``rms_tracking_error_rad`` among its columns);
- ``per_task``: ``results/subjects/per_task.csv``, one row per task (means over subjects);
- ``physiology``: ``results/subjects/physiology.csv``, one row per subject, task, arm and
  measure (``semg_BRD``, ``semg_BIC``, ``semg_TRI``, ``metabolic_elbow_muscles``) with the
  ``assisted`` and ``unassisted`` levels and ``reduction_pct`` (positive: the device reduced it).

Every function is pure; writing CSV and LaTeX is left to ``exoadapt.analysis.tables``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from exoadapt.analysis.tables import latex_table
from exoadapt.physiology.emg import paired_reduction, percent_reduction

SEMG_BRD = "semg_BRD"
METABOLIC = "metabolic_elbow_muscles"
ARMS = ("right", "left")
SEMG_COLUMNS = (
    "task_index",
    "task",
    "arm",
    "n",
    "mean_reduction_pct",
    "ci_low_pct",
    "ci_high_pct",
    "p_value",
    "paper_reduction_pct",
    "simulated",
)
COMPARISON_COLUMNS = ("quantity", "task_index", "task", "arm", "unit", "paper", "project", "note")
METABOLIC_NOTE = "simulated elbow muscles (Umberger 2003) vs the paper's whole-body respirometry"


@dataclass(frozen=True)
class PaperNumbers:
    """What the paper reports, with where it says it."""

    source: str
    rms_tracking_error_mean_rad: float
    rms_tracking_error_max_rad: float
    rms_tracking_error_max_task: int
    rms_tracking_error_min_rad: float
    rms_tracking_error_min_task: int
    cross_user_rms_range_rad: tuple[float, float]
    cross_user_tasks: tuple[int, ...]
    # Table 1, brachioradialis sEMG reduction (%), keyed by (task_index, arm); cells the
    # paper leaves empty are absent (tasks 1 and 4 use the right arm only).
    semg_brd_reduction_pct: Mapping[tuple[int, str], float]
    metabolic_task: int
    metabolic_change_pct: float  # whole-body, respirometry; negative: lower cost assisted

    def semg(self, task_index: int, arm: str) -> float:
        """Table 1's cell, NaN where the paper has none."""
        return float(self.semg_brd_reduction_pct.get((int(task_index), str(arm)), math.nan))


PAPER = PaperNumbers(
    source=(
        'RA-L 2025, "Motion Adaptation Across Users and Tasks for Exoskeletons via '
        'Meta-Learning": RMS tracking error across tasks (fig. 5 and its text), across '
        "users on tasks 1, 2 and 4 (fig. 7 and its text), Table 1 (brachioradialis sEMG "
        "reduction), task-5 metabolic cost change (whole-body respirometry)"
    ),
    rms_tracking_error_mean_rad=0.056,
    rms_tracking_error_max_rad=0.093,
    rms_tracking_error_max_task=1,
    rms_tracking_error_min_rad=0.038,
    rms_tracking_error_min_task=4,
    cross_user_rms_range_rad=(0.028, 0.042),
    cross_user_tasks=(1, 2, 4),
    semg_brd_reduction_pct={
        (1, "right"): 55.53,
        (2, "right"): 28.11,
        (3, "right"): 55.79,
        (4, "right"): 12.94,
        (5, "right"): 20.45,
        (2, "left"): 35.77,
        (3, "left"): 35.66,
        (5, "left"): 34.92,
    },
    metabolic_task=5,
    metabolic_change_pct=-29.31,
)


def _arm_order(arm: str) -> int:
    return ARMS.index(arm) if arm in ARMS else len(ARMS)


def semg_table(physiology: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Table 1: per task and arm, the mean brachioradialis sEMG reduction over subjects.

    Each subject contributes its (assisted, unassisted) mean levels; the interval and the
    paired t-test come from ``paired_reduction``. With fewer than 2 subjects only n and
    the mean are given. The paper's cell stands beside it (NaN where it has none).
    """
    rows = physiology[physiology["measure"] == SEMG_BRD]
    records = []
    for (task_index, task, arm), group in rows.groupby(["task_index", "task", "arm"]):
        levels = group.groupby("subject")[["assisted", "unassisted"]].mean()
        pairs = [(np.float64(a), np.float64(u)) for a, u in levels.itertuples(index=False)]
        if len(pairs) >= 2:
            result = paired_reduction(pairs, confidence)
            mean, low, high, p = (
                result.mean_percent,
                result.ci_low_percent,
                result.ci_high_percent,
                result.p_value,
            )
        else:
            mean = float(np.mean([percent_reduction(a, u) for a, u in pairs]))
            low = high = p = math.nan
        records.append(
            {
                "task_index": int(task_index),
                "task": str(task),
                "arm": str(arm),
                "n": len(pairs),
                "mean_reduction_pct": mean,
                "ci_low_pct": low,
                "ci_high_pct": high,
                "p_value": p,
                "paper_reduction_pct": PAPER.semg(int(task_index), str(arm)),
                "simulated": bool(group["simulated"].all()),
            }
        )
    records.sort(key=lambda r: (r["task_index"], _arm_order(r["arm"])))
    return pd.DataFrame(records, columns=list(SEMG_COLUMNS))


def _format_or_dash(value: float, fmt: str) -> str:
    return "–" if not math.isfinite(value) else format(value, fmt)


def semg_latex(
    table: pd.DataFrame,
    caption: str = "Brachioradialis sEMG reduction with assistance (Table 1)",
    label: str = "tab:semg",
    task_labels: Mapping[int, str] | None = None,
) -> str:
    """Table 1 of ``semg_table`` as LaTeX: mean ± CI half-width, p, the paper's value."""
    task_labels = task_labels or {}
    cells = []
    for row in table.itertuples(index=False):
        half = (row.ci_high_pct - row.ci_low_pct) / 2
        reduction = (
            f"{row.mean_reduction_pct:.2f} ± {half:.2f}"
            if math.isfinite(half)
            else f"{row.mean_reduction_pct:.2f}"
        )
        cells.append(
            {
                "task": f"{row.task_index}: {task_labels.get(row.task_index, row.task)}",
                "arm": row.arm,
                "n": str(row.n),
                "reduction (%)": reduction,
                "p": _format_or_dash(row.p_value, ".3g"),
                "paper (%)": _format_or_dash(row.paper_reduction_pct, ".2f"),
            }
        )
    frame = pd.DataFrame(cells, columns=["task", "arm", "n", "reduction (%)", "p", "paper (%)"])
    return latex_table(frame, caption, label, align="llrrrr")


def metabolic_changes(physiology: pd.DataFrame, task_index: int = 5) -> pd.DataFrame:
    """Per subject and arm: elbow-muscle metabolic power (W) and its change in percent
    (negative: lower with assistance), of the rows ``metabolic_elbow_muscles`` of a task."""
    rows = physiology[
        (physiology["measure"] == METABOLIC) & (physiology["task_index"] == task_index)
    ]
    frame = rows[["subject", "task", "task_index", "arm", "unassisted", "assisted"]].copy()
    frame["change_pct"] = -rows["reduction_pct"].astype(float)
    frame["arm_order"] = frame["arm"].map(_arm_order)
    frame = frame.sort_values(["subject", "arm_order"]).drop(columns="arm_order")
    return frame.reset_index(drop=True)


def mean_change_pct(changes: pd.DataFrame) -> float:
    """Mean over subjects of each subject's mean change over its arms."""
    if changes.empty:
        return math.nan
    return float(changes.groupby("subject")["change_pct"].mean().mean())


def _row(
    quantity: str,
    unit: str,
    paper: float,
    project: float,
    note: str,
    task_index: int | None = None,
    task: str = "",
    arm: str = "",
) -> dict:
    return {
        "quantity": quantity,
        "task_index": task_index,
        "task": task,
        "arm": arm,
        "unit": unit,
        "paper": float(paper),
        "project": float(project),
        "note": note,
    }


def _tracking_rows(study: pd.DataFrame, per_task: pd.DataFrame) -> list[dict]:
    tasks = per_task.sort_values("task_index")
    errors = tasks.set_index("task_index")["rms_tracking_error_rad"].astype(float)
    names = tasks.set_index("task_index")["task"].astype(str)
    high, low = int(errors.idxmax()), int(errors.idxmin())
    paper_high, paper_low = PAPER.rms_tracking_error_max_task, PAPER.rms_tracking_error_min_task
    rows = [
        _row(
            "rms_tracking_error_mean",
            "rad",
            PAPER.rms_tracking_error_mean_rad,
            errors.mean(),
            f"mean over the {len(errors)} tasks of the per-task means over subjects",
        ),
        _row(
            "rms_tracking_error_max",
            "rad",
            PAPER.rms_tracking_error_max_rad,
            errors.max(),
            f"max over tasks: paper's at task {paper_high}, project's at task {high} "
            f"({names[high]})",
        ),
        _row(
            "rms_tracking_error_min",
            "rad",
            PAPER.rms_tracking_error_min_rad,
            errors.min(),
            f"min over tasks: paper's at task {paper_low}, project's at task {low} ({names[low]})",
        ),
    ]
    for task_index, error in errors.items():
        paper, note = {
            paper_high: (PAPER.rms_tracking_error_max_rad, "paper: its max over tasks"),
            paper_low: (PAPER.rms_tracking_error_min_rad, "paper: its min over tasks"),
        }.get(int(task_index), (math.nan, "the paper gives no per-task value"))
        rows.append(
            _row(
                "rms_tracking_error",
                "rad",
                paper,
                error,
                f"mean over subjects; {note}",
                task_index=int(task_index),
                task=names[task_index],
            )
        )
    chosen = study[study["task_index"].isin(PAPER.cross_user_tasks) & (study["arm"] == "right")]
    values = chosen["rms_tracking_error_rad"].astype(float)
    tasks_text = ", ".join(str(t) for t in PAPER.cross_user_tasks)
    for end, paper, project in (
        ("min", PAPER.cross_user_rms_range_rad[0], values.min()),
        ("max", PAPER.cross_user_rms_range_rad[1], values.max()),
    ):
        rows.append(
            _row(
                f"cross_user_rms_tracking_error_{end}",
                "rad",
                paper,
                project,
                f"{end} over subjects, tasks {tasks_text}, right arm",
                arm="right",
            )
        )
    return rows


def _semg_rows(semg: pd.DataFrame) -> list[dict]:
    cells = {(int(r.task_index), str(r.arm)): r for r in semg.itertuples(index=False)}
    keys = sorted(
        set(cells) | set(PAPER.semg_brd_reduction_pct), key=lambda k: (k[0], _arm_order(k[1]))
    )
    rows = []
    for task_index, arm in keys:
        mine = cells.get((task_index, arm))
        if mine is None:
            rows.append(
                _row(
                    "semg_BRD_reduction",
                    "%",
                    PAPER.semg(task_index, arm),
                    math.nan,
                    "no project data for this cell",
                    task_index=task_index,
                    arm=arm,
                )
            )
            continue
        interval = (
            f", CI [{mine.ci_low_pct:.2f}, {mine.ci_high_pct:.2f}], p = {mine.p_value:.3g}"
            if math.isfinite(mine.ci_low_pct)
            else ""
        )
        source = "simulated sEMG (digital twin)" if mine.simulated else "recorded sEMG"
        rows.append(
            _row(
                "semg_BRD_reduction",
                "%",
                PAPER.semg(task_index, arm),
                mine.mean_reduction_pct,
                f"Table 1; {source}, n = {mine.n}{interval}",
                task_index=task_index,
                task=str(mine.task),
                arm=arm,
            )
        )
    return rows


def paper_comparison(
    study: pd.DataFrame,
    per_task: pd.DataFrame,
    semg: pd.DataFrame,
    physiology: pd.DataFrame,
) -> pd.DataFrame:
    """Every number the paper reports beside this project's.

    ``semg`` is ``semg_table``'s output; ``physiology`` gives the task-5 metabolic change.
    Tracking rows: mean, max and min over tasks, each task, and the cross-user range (right
    arm, tasks 1, 2 and 4); then each Table-1 cell; then the metabolic change.
    """
    rows = _tracking_rows(study, per_task) + _semg_rows(semg)
    changes = metabolic_changes(physiology, PAPER.metabolic_task)
    task = str(changes["task"].iloc[0]) if not changes.empty else ""
    rows.append(
        _row(
            "metabolic_change",
            "%",
            PAPER.metabolic_change_pct,
            mean_change_pct(changes),
            METABOLIC_NOTE,
            task_index=PAPER.metabolic_task,
            task=task,
        )
    )
    frame = pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS))
    frame["task_index"] = frame["task_index"].astype("Int64")
    return frame
