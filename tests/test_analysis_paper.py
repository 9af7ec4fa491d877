"""The paper's figures build with units, the simulated note and their legends; Table 1 and the
paper comparison give the hand-computed numbers, with the paper's values in the right cells."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from exoadapt.analysis.embedding import Embedding
from exoadapt.analysis.paper_figures import (
    adaptation_curves_figure,
    cross_task_figure,
    cross_user_figure,
    metabolic_figure,
    subject_colour,
    task_colour,
    tsne_figure,
    tsne_grid_figure,
)
from exoadapt.analysis.paper_inputs import TaskTrials, TrialTrace, trace_from_telemetry
from exoadapt.analysis.paper_tables import (
    COMPARISON_COLUMNS,
    PAPER,
    SEMG_COLUMNS,
    mean_change_pct,
    metabolic_changes,
    paper_comparison,
    semg_latex,
    semg_table,
)
from exoadapt.analysis.style import SIMULATED_NOTE
from exoadapt.evaluation.report import LABELS, SUMMARY_COLUMNS

TASKS = {
    1: "ok_gesture",
    2: "carry_water_pack_6kg",
    3: "tai_chi_10_cloud_hands",
    4: "dumbbell_lift",
    5: "lift_water_bucket_20kg",
}
SUBJECTS = ("S01", "S02", "S03")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def trace(label: str, error_rad: float, samples: int = 40) -> TrialTrace:
    t = np.linspace(0.0, 2.0, samples)
    reference = 1.0 + 0.5 * np.sin(t)
    return TrialTrace(label, t, reference, reference + error_rad, abs(error_rad))


def task_trials(task_index: int, subject: str = "S01", errors=(0.01, 0.02, 0.03)) -> TaskTrials:
    trials = tuple(trace(f"trial {k + 1}", e) for k, e in enumerate(errors))
    return TaskTrials(task_index, f"label {task_index}", subject, "right", trials)


def physiology_rows(
    subject: str,
    task_index: int,
    arm: str,
    measure: str,
    assisted: float,
    unassisted: float,
) -> dict:
    return {
        "subject": subject,
        "task": TASKS[task_index],
        "task_index": task_index,
        "arm": arm,
        "measure": measure,
        "unit": "W" if measure.startswith("metabolic") else "MVC fraction",
        "assisted": assisted,
        "unassisted": unassisted,
        "reduction_pct": 100 * (unassisted - assisted) / unassisted,
        "pairs": 5,
        "simulated": True,
    }


@pytest.fixture
def physiology() -> pd.DataFrame:
    rows = [
        # Table 1, task 1 right: reductions 50, 40 and 40 %.
        physiology_rows("S01", 1, "right", "semg_BRD", 0.5, 1.0),
        physiology_rows("S02", 1, "right", "semg_BRD", 0.6, 1.0),
        physiology_rows("S03", 1, "right", "semg_BRD", 0.3, 0.5),
        # Task 2, right arm for all, left arm for one subject only.
        physiology_rows("S01", 2, "right", "semg_BRD", 0.2, 0.4),
        physiology_rows("S02", 2, "right", "semg_BRD", 0.3, 0.4),
        physiology_rows("S01", 2, "left", "semg_BRD", 0.3, 0.4),
        physiology_rows("S03", 4, "right", "semg_BRD", 0.9, 1.0),
        physiology_rows("S01", 4, "right", "semg_BRD", 0.8, 1.0),
        # Other muscles must not leak into Table 1.
        physiology_rows("S01", 1, "right", "semg_BIC", 0.9, 1.0),
        physiology_rows("S02", 1, "right", "semg_BIC", 0.1, 1.0),
        # Task 5 metabolic: S01 -20 % and -40 % (mean -30), S02 -10 % (right only).
        physiology_rows("S01", 5, "right", "metabolic_elbow_muscles", 8.0, 10.0),
        physiology_rows("S01", 5, "left", "metabolic_elbow_muscles", 6.0, 10.0),
        physiology_rows("S02", 5, "right", "metabolic_elbow_muscles", 9.0, 10.0),
    ]
    return pd.DataFrame(rows)


def texts_of(figure: plt.Figure) -> str:
    parts = [text.get_text() for text in figure.findobj(plt.Text)]
    return "\n".join(parts)


def legend_labels(figure: plt.Figure) -> list[str]:
    legends = list(figure.legends) + [a.get_legend() for a in figure.axes if a.get_legend()]
    return [text.get_text() for legend in legends for text in legend.get_texts()]


# --- figures ---------------------------------------------------------------------------


def test_task_and_subject_colours_are_fixed_and_distinct():
    colours = {task_colour(i) for i in range(1, 6)}
    assert len(colours) == 5 and task_colour(9) == "0.5"
    assert subject_colour("S01") != subject_colour("S02")
    assert subject_colour("S03") == subject_colour("S03")


def test_a_trace_from_telemetry_keeps_only_the_rows_that_ran():
    telemetry = pd.DataFrame(
        {
            "t": [0.0, 0.1, 0.2, 0.3],
            "q": [1.0, 1.1, 1.2, 9.0],
            "q_reference": [1.0, 1.0, 1.0, 0.0],
            "status": ["run", "run", "run", "end_of_session"],
        }
    )
    result = trace_from_telemetry("trial 1", telemetry)
    assert result.t_s.tolist() == [0.0, 0.1, 0.2]
    assert result.rms_error_rad == pytest.approx(math.sqrt((0.1**2 + 0.2**2) / 3))
    with pytest.raises(ValueError, match="one length"):
        TrialTrace("bad", np.zeros(3), np.zeros(2), np.zeros(3), 0.0)


def test_the_cross_task_figure_has_a_panel_and_an_error_strip_per_task():
    figure = cross_task_figure({i: task_trials(i) for i in (3, 1, 2, 4, 5)})
    assert len(figure.axes) == 10
    angles = figure.axes[::2]
    assert [a.get_title(loc="left") for a in angles] == [
        f"task {i}: label {i}" for i in range(1, 6)
    ]
    # Mean over the trials of each trial's RMS: 0.02 rad.
    assert "0.0200 rad (1.146 deg)" in angles[0].get_title(loc="right")
    assert all(a.get_ylabel().endswith("(deg)") for a in figure.axes)
    assert figure.axes[-1].get_xlabel().startswith("time (s)")
    assert SIMULATED_NOTE in figure.get_suptitle()
    assert "desired (reference)" in legend_labels(figure)
    # Trials one after another: three 2 s trials span 6 s, two separators between them.
    assert angles[0].get_xlim() == pytest.approx((0.0, 6.0))
    separators = [line for line in angles[0].lines if line.get_linestyle() == ":"]
    assert len(separators) == 2


def test_the_cross_user_figure_shows_each_subject_and_the_mean_reduction(physiology):
    trials = {
        i: [task_trials(i, s, (0.01 * (n + 1),)) for n, s in enumerate(SUBJECTS)] for i in (1, 2, 4)
    }
    figure = cross_user_figure(trials, physiology)
    assert len(figure.axes) == 6
    top, bottom = figure.axes[:3], figure.axes[3:]
    assert "0.0100-0.0300 rad" in top[0].get_title()
    assert all(a.get_xlabel() == "time (s)" for a in top)
    assert top[0].get_ylabel() == "elbow angle (deg)"
    assert bottom[0].get_ylabel() == "BRD sEMG reduction (%)"
    # Task 1: reductions 50, 40, 40 -> mean 43.3 %; the BIC rows are left out.
    assert "mean 43.3 %" in bottom[0].get_title()
    assert "55.53 %" in bottom[0].get_title()
    assert [bar.get_height() for bar in bottom[0].patches] == pytest.approx([50, 40, 40])
    assert SIMULATED_NOTE in figure.get_suptitle()
    assert {"S01", "S02", "S03", "desired", "actual"} <= set(legend_labels(figure))


def embedding(labels: tuple[str, ...], silhouette: float = 0.5) -> Embedding:
    points = np.arange(2 * len(labels), dtype=float).reshape(-1, 2)
    return Embedding(
        points=points,
        labels=labels,
        perplexity=4.0,
        pca_dimensions=5,
        pca_variance_kept=0.9,
        silhouette=silhouette,
        knn_accuracy=0.75,
        knn_k=3,
        chance_accuracy=0.25,
    )


def test_the_tsne_figure_carries_its_score_and_named_legend():
    labels = ("ok_gesture", "dumbbell_lift") * 3
    figure = tsne_figure(
        embedding(labels),
        "policies by task",
        "task",
        label_names={"ok_gesture": "1: OK gesture", "dumbbell_lift": "4: dumbbell lift"},
        colours={"ok_gesture": task_colour(1), "dumbbell_lift": task_colour(4)},
    )
    (axis,) = figure.axes
    assert axis.get_xlabel() == "t-SNE 1 (a.u.)" and axis.get_ylabel() == "t-SNE 2 (a.u.)"
    score = axis.get_title()
    assert "silhouette 0.50" in score and "3-NN accuracy 75% (chance 25%)" in score
    assert "perplexity 4" in score and "PCA 5 dims (90% variance)" in score
    assert legend_labels(figure) == ["1: OK gesture", "4: dumbbell lift"]
    assert SIMULATED_NOTE in figure.get_suptitle()


def test_the_tsne_grid_has_a_panel_per_task_and_one_legend_of_subjects():
    labels = ("S01", "S02", "S03", "S01", "S02", "S03")
    embeddings = {TASKS[i]: embedding(labels, silhouette=i / 10) for i in range(1, 6)}
    figure = tsne_grid_figure(embeddings, "per task", panel_titles={"ok_gesture": "1: OK"})
    assert len(figure.axes) == 6
    panels = [a for a in figure.axes if a.axison]
    assert len(panels) == 5
    assert panels[0].get_title().startswith("1: OK\nsilhouette 0.10")
    assert "silhouette 0.50" in panels[4].get_title()
    assert legend_labels(figure) == list(SUBJECTS)
    assert SIMULATED_NOTE in figure.get_suptitle()


def test_the_metabolic_figure_gives_power_change_and_the_paper_only_as_text(physiology):
    figure = metabolic_figure(physiology)
    assert len(figure.axes) == 3
    right, left, change = figure.axes
    assert right.get_ylabel() == "elbow-muscle metabolic power (W)"
    assert change.get_ylabel() == "change with assistance (%)"
    assert [right.get_title(), left.get_title()] == ["right arm", "left arm"]
    text = texts_of(figure)
    assert "Umberger et al. 2003" in text and SIMULATED_NOTE in text
    assert "-29.31 %" in change.get_title()
    # Mean over subjects of each one's mean over arms: (-30 + -10) / 2.
    assert "mean over subjects -20.0 %" in legend_labels(figure)
    levels = [line.get_ydata()[0] for line in change.lines]
    assert all(level != pytest.approx(PAPER.metabolic_change_pct) for level in levels)


def errors_table() -> pd.DataFrame:
    rows = []
    for protocol in ("seen_task_unseen_user", "unseen_task_seen_user", "unseen_task_unseen_user"):
        for method in ("meta", "pretrain_finetune"):
            for steps in range(11):
                value = 2.0 / (1 + steps)
                rows.append((protocol, method, steps, 100, 5, 8, value, value * 0.9, value * 1.1))
        for method, steps, value in (
            ("scratch", 300, 1.5),
            ("promp", 0, 1.2),
            ("zero_order_hold", 0, 4.0),
            ("constant_velocity", 0, 1.8),
        ):
            rows.append((protocol, method, steps, 100, 5, 8, value, value - 0.1, value + 0.1))
        rows.append((protocol, "meta", 0, 50, 5, 8, 0.5, 0.4, 0.6))
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def test_the_adaptation_curves_have_a_log_panel_per_protocol_and_every_method():
    figure = adaptation_curves_figure(errors_table(), horizon_ms=100)
    assert len(figure.axes) == 3
    assert [a.get_title().split("\n")[0] for a in figure.axes] == [
        "seen task unseen user",
        "unseen task seen user",
        "unseen task unseen user",
    ]
    assert all(a.get_yscale() == "log" for a in figure.axes)
    assert figure.axes[0].get_ylabel() == "RMSE at 100 ms (deg)"
    labels = legend_labels(figure)
    assert LABELS["meta"] in labels and f"{LABELS['scratch']} (300 steps)" in labels
    assert len(labels) == 6
    meta = figure.axes[0].lines[0]
    assert list(meta.get_xdata()) == list(range(11))
    with pytest.raises(ValueError, match="200 ms"):
        adaptation_curves_figure(errors_table(), horizon_ms=200)


# --- tables ----------------------------------------------------------------------------


def test_the_paper_numbers_sit_in_their_cells():
    assert PAPER.semg(1, "right") == 55.53 and PAPER.semg(4, "right") == 12.94
    assert PAPER.semg(2, "left") == 35.77 and PAPER.semg(5, "left") == 34.92
    assert math.isnan(PAPER.semg(1, "left")) and math.isnan(PAPER.semg(4, "left"))
    assert PAPER.cross_user_rms_range_rad == (0.028, 0.042)
    assert PAPER.metabolic_change_pct == -29.31 and "RA-L 2025" in PAPER.source


def test_table_1_matches_a_hand_computed_paired_reduction(physiology):
    table = semg_table(physiology, confidence=0.95)
    assert list(table.columns) == list(SEMG_COLUMNS)
    assert list(zip(table["task_index"], table["arm"], strict=True)) == [
        (1, "right"),
        (2, "right"),
        (2, "left"),
        (4, "right"),
    ]
    first = table.iloc[0]
    reductions = np.array([50.0, 40.0, 40.0])
    half = stats.t.ppf(0.975, 2) * reductions.std(ddof=1) / math.sqrt(3)
    assert first["n"] == 3
    assert first["mean_reduction_pct"] == pytest.approx(130 / 3)
    assert (first["ci_low_pct"], first["ci_high_pct"]) == pytest.approx(
        (130 / 3 - half, 130 / 3 + half)
    )
    expected_p = stats.ttest_rel([0.5, 0.6, 0.3], [1.0, 1.0, 0.5]).pvalue
    assert first["p_value"] == pytest.approx(expected_p)
    assert first["paper_reduction_pct"] == 55.53 and bool(first["simulated"])
    # One subject: the mean only.
    lone = table.iloc[2]
    assert lone["n"] == 1 and lone["mean_reduction_pct"] == pytest.approx(25.0)
    assert np.isnan([lone["ci_low_pct"], lone["ci_high_pct"], lone["p_value"]]).all()
    assert lone["paper_reduction_pct"] == 35.77


def test_table_1_in_latex_shows_mean_and_half_width_and_dashes_where_none(physiology):
    table = semg_table(physiology)
    latex = semg_latex(table, task_labels={1: "OK gesture"})
    half = (table["ci_high_pct"].iloc[0] - table["ci_low_pct"].iloc[0]) / 2
    # Plain LaTeX: the plus-minus and the dash of an empty cell written as commands.
    assert f"1: OK gesture & right & 3 & 43.33 $\\pm$ {half:.2f}" in latex
    assert r"2: carry\_water\_pack\_6kg & left & 1 & 25.00 & -- & 35.77 \\" in latex
    assert r"\begin{tabular}{llrrrr}" in latex


def test_the_metabolic_change_is_the_mean_over_subjects_of_their_arm_means(physiology):
    changes = metabolic_changes(physiology, 5)
    assert list(changes["arm"]) == ["right", "left", "right"]
    assert list(changes["change_pct"]) == pytest.approx([-20.0, -40.0, -10.0])
    assert mean_change_pct(changes) == pytest.approx(-20.0)
    assert math.isnan(mean_change_pct(metabolic_changes(physiology, 3)))


def study_tables() -> tuple[pd.DataFrame, pd.DataFrame]:
    per_task = pd.DataFrame(
        {
            "task_index": [1, 2, 3, 4, 5],
            "task": list(TASKS.values()),
            "rms_tracking_error_rad": [0.02, 0.03, 0.01, 0.05, 0.04],
        }
    )
    study = pd.DataFrame(
        [
            ("S01", 1, "right", 0.020),
            ("S02", 1, "right", 0.025),
            ("S01", 2, "right", 0.015),
            ("S01", 2, "left", 0.001),  # left arm: not in the cross-user range
            ("S01", 3, "right", 0.900),  # task 3: not in the cross-user range
            ("S02", 4, "right", 0.060),
        ],
        columns=["subject", "task_index", "arm", "rms_tracking_error_rad"],
    )
    study["task"] = study["task_index"].map(TASKS)
    return study, per_task


def test_the_comparison_puts_every_paper_number_beside_the_project(physiology):
    study, per_task = study_tables()
    table = paper_comparison(study, per_task, semg_table(physiology), physiology)
    assert list(table.columns) == list(COMPARISON_COLUMNS)
    by = table.set_index("quantity")
    mean = by.loc["rms_tracking_error_mean"]
    assert (mean["paper"], mean["project"]) == pytest.approx((0.056, 0.03))
    high, low = by.loc["rms_tracking_error_max"], by.loc["rms_tracking_error_min"]
    assert (high["paper"], high["project"]) == pytest.approx((0.093, 0.05))
    assert "project's at task 4" in high["note"] and "paper's at task 1" in high["note"]
    assert (low["paper"], low["project"]) == pytest.approx((0.038, 0.01))
    assert "project's at task 3" in low["note"]

    per = table[table["quantity"] == "rms_tracking_error"].set_index("task_index")
    assert per.loc[1, "paper"] == 0.093 and per.loc[4, "paper"] == 0.038
    assert per.loc[[2, 3, 5], "paper"].isna().all()
    assert per["project"].tolist() == pytest.approx([0.02, 0.03, 0.01, 0.05, 0.04])

    assert by.loc["cross_user_rms_tracking_error_min", "project"] == pytest.approx(0.015)
    assert by.loc["cross_user_rms_tracking_error_max", "project"] == pytest.approx(0.060)
    assert by.loc["cross_user_rms_tracking_error_min", "paper"] == 0.028

    semg = table[table["quantity"] == "semg_BRD_reduction"]
    cells = {(int(r.task_index), r.arm): (r.paper, r.project) for r in semg.itertuples()}
    assert len(cells) == 8  # the paper's eight cells; the project has data in four
    assert cells[(1, "right")] == pytest.approx((55.53, 130 / 3))
    assert cells[(2, "left")] == pytest.approx((35.77, 25.0))
    assert cells[(3, "left")][0] == 35.66 and math.isnan(cells[(3, "left")][1])

    metabolic = by.loc["metabolic_change"]
    assert (metabolic["paper"], metabolic["project"]) == pytest.approx((-29.31, -20.0))
    assert "Umberger 2003" in metabolic["note"] and metabolic["task_index"] == 5


def test_a_figure_of_recorded_sessions_is_not_labelled_simulated():
    from exoadapt.analysis.paper_inputs import source_note

    twin = task_trials(1)
    t = np.linspace(0.0, 1.0, 20)
    rig = TaskTrials(2, "label 2", "S01", "right", (TrialTrace("a", t, t, t, 0.0, recorded=True),))
    assert source_note([twin]) == SIMULATED_NOTE
    assert source_note([rig]) == "recorded sessions"
    assert source_note([twin, rig]) == f"{SIMULATED_NOTE} and recorded sessions"
    figure = cross_task_figure({2: rig}, note=source_note([rig]))
    assert "recorded sessions" in figure.get_suptitle()
    assert SIMULATED_NOTE not in figure.get_suptitle()
