"""The paper's figures from loaded data: each function returns a Figure, the caller saves it
(``exoadapt.analysis.style.save_figure``).

- ``cross_task_figure`` (paper fig. 5): desired vs actual elbow angle on each task;
- ``cross_user_figure`` (fig. 7): the same across subjects on tasks 1, 2 and 4, with the
  brachioradialis sEMG reduction per subject;
- ``tsne_figure`` / ``tsne_grid_figure`` (figs. 6 and 8): t-SNE of the adapted policies;
- ``metabolic_figure``: the task-5 elbow-muscle metabolic power, unassisted vs assisted;
- ``adaptation_curves_figure``: forecast error against adaptation steps, per protocol.

One colour per task (``TASK_COLOURS``, by task index) and per subject (``subject_colour``)
throughout; figures made from the digital twin say so (``SIMULATED_NOTE``).
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

from exoadapt.analysis.embedding import Embedding
from exoadapt.analysis.paper_inputs import TaskTrials
from exoadapt.analysis.paper_tables import (
    PAPER,
    SEMG_BRD,
    mean_change_pct,
    metabolic_changes,
)
from exoadapt.analysis.style import SIMULATED_NOTE, STYLE
from exoadapt.evaluation.report import LABELS as METHOD_LABELS
from exoadapt.evaluation.settings import ADAPTED_METHODS, EVALUATION_PROTOCOLS, METHODS

# Colour-blind-safe Dark2 for the five study tasks; tab10 for subjects, so neither is
# mistaken for the other when a figure shows both.
TASK_COLOURS = {1: "#1b9e77", 2: "#d95f02", 3: "#7570b3", 4: "#e7298a", 5: "#66a61e"}
_SUBJECT_PALETTE = plt.get_cmap("tab10").colors
DESIRED_COLOUR = "0.15"
METHOD_COLOURS = dict(zip(METHODS, plt.get_cmap("tab10").colors, strict=False))
METABOLIC_NOTE = f"elbow muscles only, Umberger et al. 2003 model, {SIMULATED_NOTE}"


def task_colour(task_index: int) -> str:
    """The colour of a study task (grey for any other)."""
    return TASK_COLOURS.get(int(task_index), "0.5")


def subject_colour(subject: str) -> tuple[float, float, float]:
    """The colour of a subject, from the number in its id ("S01" -> the first)."""
    digits = re.findall(r"\d+", subject)
    index = int(digits[-1]) - 1 if digits else sum(map(ord, subject))
    return _SUBJECT_PALETTE[index % len(_SUBJECT_PALETTE)]


def _rms_text(rad: float) -> str:
    return f"{rad:.4f} rad ({math.degrees(rad):.3f} deg)"


def cross_task_figure(trials: Mapping[int, TaskTrials], note: str = SIMULATED_NOTE) -> plt.Figure:
    """Paper fig. 5: per task, desired vs actual elbow angle over the scored trials, one
    after another, with the tracking error below and its RMS in the panel."""
    chosen = [trials[index] for index in sorted(trials)]
    if not chosen:
        raise ValueError("no task to plot")
    with plt.rc_context(STYLE):
        figure, axes = plt.subplots(
            2 * len(chosen),
            1,
            figsize=(7.0, 1.9 * len(chosen)),
            layout="constrained",
            gridspec_kw={"height_ratios": [3, 1] * len(chosen)},
        )
        for row, task in enumerate(chosen):
            angle, error = axes[2 * row], axes[2 * row + 1]
            error.sharex(angle)
            colour = task_colour(task.task_index)
            offset = 0.0
            for k, trial in enumerate(task.trials):
                t = np.asarray(trial.t_s, float) + offset
                reference = np.degrees(trial.q_reference_rad)
                actual = np.degrees(trial.q_rad)
                # The desired trace goes on top, dashed, so both show where they coincide.
                angle.plot(t, actual, color=colour, lw=1.6)
                angle.plot(t, reference, color=DESIRED_COLOUR, lw=0.6, dashes=(3, 3))
                error.plot(t, actual - reference, color=colour, lw=0.6)
                if k:
                    for axis in (angle, error):
                        axis.axvline(offset, color="0.4", lw=0.5, ls=":")
                offset = float(t[-1]) if t.size else offset
            error.axhline(0.0, color="0.3", lw=0.5)
            angle.set_title(f"task {task.task_index}: {task.task_label}", loc="left", fontsize=8.5)
            angle.set_title(
                f"RMS error (mean of {len(task.trials)} trials): "
                f"{_rms_text(task.mean_rms_error_rad)}",
                loc="right",
                fontsize=7.5,
            )
            angle.set_ylabel("elbow (deg)")
            error.set_ylabel("error\n(deg)", fontsize=7.5)
            error.tick_params(labelsize=7)
            angle.tick_params(labelbottom=False)
            angle.set_xlim(0.0, offset)
        counts = sorted({len(task.trials) for task in chosen})
        axes[-1].set_xlabel(
            f"time (s), {'/'.join(map(str, counts))} scored trials one after another"
        )
        figure.legend(
            handles=[
                Line2D([], [], color="0.3", lw=1.4, label="actual (measured, task colour)"),
                Line2D(
                    [], [], color=DESIRED_COLOUR, lw=0.9, dashes=(3, 3), label="desired (reference)"
                ),
                Line2D([], [], color="0.4", lw=0.6, ls=":", label="start of the next trial"),
            ],
            loc="outside lower center",
            ncols=3,
            fontsize=7.5,
        )
        first = chosen[0]
        figure.suptitle(
            f"Desired vs actual elbow angle across tasks, {first.subject} {first.arm} arm, "
            f"{note}; error = actual - desired",
            fontsize=9,
        )
    return figure


def _range_text(values: Sequence[float]) -> str:
    low, high = min(values), max(values)
    return f"{low:.4f}-{high:.4f} rad ({math.degrees(low):.3f}-{math.degrees(high):.3f} deg)"


def cross_user_figure(
    trials: Mapping[int, Sequence[TaskTrials]],
    semg: pd.DataFrame,
    tasks: Sequence[int] = (1, 2, 4),
    trial: int = 0,
    arm: str = "right",
    note: str = SIMULATED_NOTE,
) -> plt.Figure:
    """Paper fig. 7: per task, desired vs actual for each subject (trial ``trial`` of each),
    with the range over subjects of their mean RMS error over the trials given; below, each
    subject's brachioradialis sEMG reduction and the cross-subject mean.

    ``semg`` is the physiology table (rows ``measure == "semg_BRD"`` of ``arm`` are used)."""
    rows = semg[(semg["measure"] == SEMG_BRD) & (semg["arm"] == arm)]
    subjects: set[str] = set()
    with plt.rc_context(STYLE):
        figure, axes = plt.subplots(
            2,
            len(tasks),
            figsize=(7.0, 5.6),
            layout="constrained",
            squeeze=False,
            gridspec_kw={"height_ratios": [3, 2]},
        )
        for column, task_index in enumerate(tasks):
            top, bottom = axes[0, column], axes[1, column]
            people = sorted(trials.get(task_index, ()), key=lambda p: p.subject)
            for person in people:
                shown = person.trials[trial]
                colour = subject_colour(person.subject)
                top.plot(shown.t_s, np.degrees(shown.q_rad), color=colour, lw=1.3)
                top.plot(
                    shown.t_s,
                    np.degrees(shown.q_reference_rad),
                    color=DESIRED_COLOUR,
                    lw=0.5,
                    dashes=(3, 3),
                )
            subjects.update(person.subject for person in people)
            name = people[0].task_label if people else ""
            title = textwrap.fill(f"task {task_index}: {name}".rstrip(": "), 34)
            if people:
                title += "\nRMS error, range over subjects:\n" + _range_text(
                    [person.mean_rms_error_rad for person in people]
                )
            top.set_title(title, fontsize=7.5)
            top.set_xlabel("time (s)")
            top.tick_params(labelsize=7.5)

            mine = rows[rows["task_index"] == task_index]
            per_subject = mine.groupby("subject")["reduction_pct"].mean().sort_index()
            subjects.update(per_subject.index)
            positions = np.arange(len(per_subject))
            bottom.bar(
                positions,
                per_subject.to_numpy(),
                color=[subject_colour(s) for s in per_subject.index],
                width=0.7,
            )
            bottom.set_xticks(positions, per_subject.index, fontsize=7.5)
            bottom.tick_params(axis="y", labelsize=7.5)
            bottom.axhline(0.0, color="0.3", lw=0.6)
            mean_text = "no data"
            if len(per_subject):
                mean = float(per_subject.mean())
                bottom.axhline(mean, color="black", lw=1.2)
                mean_text = f"mean {mean:.1f} %"
            paper = PAPER.semg(task_index, arm)
            paper_text = f"{paper:.2f} %" if math.isfinite(paper) else "none"
            bottom.set_title(f"{mean_text}\npaper (measured): {paper_text}", fontsize=7.5)
            bottom.grid(axis="x", visible=False)
        axes[0, 0].set_ylabel("elbow angle (deg)")
        axes[1, 0].set_ylabel("BRD sEMG reduction (%)")
        handles = [Line2D([], [], color=subject_colour(s), lw=4, label=s) for s in sorted(subjects)]
        figure.legend(
            handles=[
                *handles,
                Line2D([], [], color="0.3", lw=1.3, label="actual"),
                Line2D([], [], color=DESIRED_COLOUR, lw=0.8, dashes=(3, 3), label="desired"),
                Line2D([], [], color="black", lw=1.2, label="mean over subjects"),
            ],
            loc="outside lower center",
            ncols=len(handles) + 3,
            fontsize=7,
            handlelength=1.8,
            columnspacing=1.2,
        )
        figure.suptitle(
            f"Across users, {arm} arm, trial {trial + 1} of each: tracking (top), "
            f"brachioradialis sEMG reduction (bottom)\n{note}",
            fontsize=9,
        )
    return figure


def _score_text(embedding: Embedding, compact: bool = False) -> str:
    accuracy, variance = ("NN", "var.") if compact else ("NN accuracy", "variance")
    return (
        f"silhouette {embedding.silhouette:.2f}, {embedding.knn_k}-{accuracy} "
        f"{embedding.knn_accuracy:.0%} (chance {embedding.chance_accuracy:.0%})\n"
        f"perplexity {embedding.perplexity:.3g}, PCA {embedding.pca_dimensions} dims "
        f"({embedding.pca_variance_kept:.0%} {variance})"
    )


def _label_colours(
    labels: Sequence[str],
    colours: Mapping[str, object] | None,
    label_names: Mapping[str, str],
) -> dict[str, object]:
    """A colour per label, in legend order: that of ``colours``, else of ``label_names``,
    else sorted; the rest sorted after."""
    present = set(labels)
    preferred = list(colours or label_names)
    ordered = [label for label in preferred if label in present]
    ordered += sorted(present - set(ordered))
    if colours is not None:
        return {label: colours.get(label, "0.5") for label in ordered}
    if all(re.fullmatch(r"S\d+", label) for label in ordered):
        return {label: subject_colour(label) for label in ordered}
    return {label: _SUBJECT_PALETTE[i % len(_SUBJECT_PALETTE)] for i, label in enumerate(ordered)}


def _scatter_embedding(axis: Axes, embedding: Embedding, palette: Mapping[str, object]) -> None:
    labels = np.asarray(embedding.labels)
    for label, colour in palette.items():
        mine = embedding.points[labels == label]
        if len(mine):
            axis.scatter(
                mine[:, 0], mine[:, 1], s=22, color=colour, edgecolor="white", linewidth=0.4
            )
    axis.set_xlabel("t-SNE 1 (a.u.)")
    axis.set_ylabel("t-SNE 2 (a.u.)")


def _legend_handles(palette: Mapping[str, object], label_names: Mapping[str, str]) -> list[Line2D]:
    return [
        Line2D([], [], ls="", marker="o", ms=5, color=colour, label=label_names.get(label, label))
        for label, colour in palette.items()
    ]


def tsne_figure(
    embedding: Embedding,
    title: str,
    legend_title: str,
    label_names: Mapping[str, str] | None = None,
    colours: Mapping[str, object] | None = None,
    note: str | None = SIMULATED_NOTE,
) -> plt.Figure:
    """Paper fig. 6: the t-SNE of the adapted policies coloured by label, with its score.

    ``colours`` maps a label to a colour (e.g. task ids to ``task_colour``) and sets the
    legend order; by default subject ids get their subject colour, others a palette."""
    label_names = label_names or {}
    palette = _label_colours(embedding.labels, colours, label_names)
    handles = _legend_handles(palette, label_names)
    longest = max(len(handle.get_label()) for handle in handles)
    with plt.rc_context(STYLE):
        figure, axis = plt.subplots(figsize=(5.0, 4.6), layout="constrained")
        _scatter_embedding(axis, embedding, palette)
        axis.set_title(_score_text(embedding), fontsize=7.5)
        figure.legend(
            handles=handles,
            title=legend_title,
            loc="outside lower center",
            ncols=1 if longest > 30 else min(len(handles), 3),
            title_fontsize=8,
        )
        figure.suptitle(f"{title}\n{note}" if note else title, fontsize=9)
    return figure


def tsne_grid_figure(
    embeddings: Mapping[str, Embedding],
    title: str,
    legend_title: str = "subject",
    panel_titles: Mapping[str, str] | None = None,
    label_names: Mapping[str, str] | None = None,
    colours: Mapping[str, object] | None = None,
    note: str | None = SIMULATED_NOTE,
    columns: int = 3,
) -> plt.Figure:
    """Paper fig. 8: one t-SNE panel per key (e.g. per task, coloured by subject), each
    with its own score; one legend for all, in a spare grid cell when there is one."""
    if not embeddings:
        raise ValueError("no embedding to plot")
    panel_titles = panel_titles or {}
    label_names = label_names or {}
    every_label = [label for e in embeddings.values() for label in e.labels]
    palette = _label_colours(every_label, colours, label_names)
    columns = min(columns, len(embeddings))
    rows = math.ceil(len(embeddings) / columns)
    with plt.rc_context(STYLE):
        figure, axes = plt.subplots(
            rows,
            columns,
            figsize=(2.4 * columns, 2.75 * rows),
            layout="constrained",
            squeeze=False,
        )
        for axis, (key, embedding) in zip(axes.flat, embeddings.items(), strict=False):
            _scatter_embedding(axis, embedding, palette)
            name = textwrap.fill(panel_titles.get(key, key), 40)
            axis.set_title(f"{name}\n{_score_text(embedding, compact=True)}", fontsize=6)
            axis.tick_params(labelsize=6.5)
            axis.xaxis.label.set_size(7.5)
            axis.yaxis.label.set_size(7.5)
        spare = list(axes.flat)[len(embeddings) :]
        for axis in spare:
            axis.set_axis_off()
        handles = _legend_handles(palette, label_names)
        if spare:
            spare[0].legend(handles=handles, title=legend_title, loc="center", title_fontsize=8)
        else:
            figure.legend(
                handles=handles, title=legend_title, loc="outside right upper", title_fontsize=8
            )
        figure.suptitle(f"{title}, {note}" if note else title, fontsize=9)
    return figure


def metabolic_figure(
    metabolic: pd.DataFrame, task_index: int = 5, task_label: str | None = None
) -> plt.Figure:
    """Task 5: elbow-muscle metabolic power per subject and arm, unassisted vs assisted,
    and its change in percent; the paper's whole-body figure as reference text only."""
    changes = metabolic_changes(metabolic, task_index)
    if changes.empty:
        raise ValueError(f"no metabolic_elbow_muscles rows for task {task_index}")
    arms = [arm for arm in ("right", "left") if arm in set(changes["arm"])]
    subjects = sorted(set(changes["subject"]))
    colour = task_colour(task_index)
    positions = np.arange(len(subjects))
    with plt.rc_context(STYLE):
        figure, axes = plt.subplots(
            1,
            len(arms) + 1,
            figsize=(7.0, 3.4),
            layout="constrained",
            gridspec_kw={"width_ratios": [1.0] * len(arms) + [1.1]},
        )
        power_axes, change = axes[: len(arms)], axes[-1]
        for axis, arm in zip(power_axes, arms, strict=True):
            mine = changes[changes["arm"] == arm].set_index("subject").reindex(subjects)
            axis.bar(
                positions - 0.2,
                mine["unassisted"],
                width=0.4,
                color="0.75",
                label="unassisted",
            )
            axis.bar(positions + 0.2, mine["assisted"], width=0.4, color=colour, label="assisted")
            axis.set_xticks(positions, subjects, fontsize=7.5)
            axis.set_title(f"{arm} arm", fontsize=8.5)
            axis.grid(axis="x", visible=False)
            axis.set_ylim(0.0, float(np.nanmax(changes[["unassisted", "assisted"]])) * 1.22)
            for x, (before, after, pct) in zip(
                positions, mine[["unassisted", "assisted", "change_pct"]].to_numpy(), strict=True
            ):
                if np.isfinite(pct):
                    axis.text(
                        x,
                        max(before, after),
                        f"{pct:+.0f}%",
                        ha="center",
                        va="bottom",
                        fontsize=6,
                    )
        power_axes[0].set_ylabel("elbow-muscle metabolic power (W)")
        power_axes[0].legend(loc="upper left", ncols=2, fontsize=7)
        width = 0.8 / len(arms)
        for k, arm in enumerate(arms):
            mine = changes[changes["arm"] == arm].set_index("subject").reindex(subjects)
            change.bar(
                positions + (k - (len(arms) - 1) / 2) * width,
                mine["change_pct"],
                width=width,
                color=colour,
                alpha=1.0 if k == 0 else 0.55,
                label=f"{arm} arm",
            )
        mean = mean_change_pct(changes)
        change.axhline(0.0, color="0.3", lw=0.6)
        change.axhline(mean, color="black", lw=1.2, label=f"mean over subjects {mean:+.1f} %")
        change.set_xticks(positions, subjects, fontsize=7.5)
        change.grid(axis="x", visible=False)
        change.set_ylabel("change with assistance (%)")
        # The paper's number is whole-body respirometry: a reference in words, not a datum.
        change.set_title(
            "change (negative: lower cost)\npaper (whole-body respirometry):\n"
            f"{PAPER.metabolic_change_pct:+.2f} %, a reference only",
            fontsize=7.5,
        )
        lowest = min(float(np.nanmin(changes["change_pct"])), 0.0)
        highest = max(float(np.nanmax(changes["change_pct"])), 0.0)
        span = max(highest - lowest, 1.0)
        change.set_ylim(lowest - 0.6 * span, highest + 0.08 * span)
        change.legend(loc="lower left", fontsize=7)
        name = task_label or str(changes["task"].iloc[0])
        figure.suptitle(
            f"Metabolic power on task {task_index} ({name})\n{METABOLIC_NOTE}", fontsize=9
        )
    return figure


def _log_axis(axis: Axes) -> None:
    axis.set_yscale("log")
    axis.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0)))
    axis.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    axis.yaxis.set_minor_formatter(NullFormatter())


def adaptation_curves_figure(
    errors: pd.DataFrame,
    horizon_ms: int = 100,
    confidence: float = 0.95,
    note: str | None = None,
) -> plt.Figure:
    """Forecast RMSE at one horizon against adaptation steps, one panel per protocol: the
    adapted methods as curves with their interval bands, the others as reference lines.

    ``errors`` is the evaluation's summary (``results/evaluation/errors.csv``)."""
    at_horizon = errors[errors["horizon_ms"] == horizon_ms]
    protocols = [p for p in EVALUATION_PROTOCOLS if p in set(at_horizon["protocol"])]
    if not protocols:
        raise ValueError(f"no errors at the {horizon_ms} ms horizon")
    with plt.rc_context(STYLE):
        figure, axes = plt.subplots(
            1,
            len(protocols),
            figsize=(7.0, 3.4),
            layout="constrained",
            sharey=True,
            squeeze=False,
        )
        handles: dict[str, object] = {}
        for axis, protocol in zip(axes[0], protocols, strict=True):
            rows = at_horizon[at_horizon["protocol"] == protocol]
            for method in METHODS:
                mine = rows[rows["method"] == method].sort_values("steps")
                if mine.empty:
                    continue
                colour = METHOD_COLOURS[method]
                label = METHOD_LABELS.get(method, method)
                if method in ADAPTED_METHODS:
                    (line,) = axis.plot(
                        mine["steps"], mine["rmse_deg"], "o-", ms=2.5, lw=1.1, color=colour
                    )
                    axis.fill_between(
                        mine["steps"],
                        mine["ci_low_deg"],
                        mine["ci_high_deg"],
                        color=colour,
                        alpha=0.2,
                        lw=0,
                    )
                else:
                    steps = int(mine["steps"].iloc[0])
                    if steps:
                        label = f"{label} ({steps} steps)"
                    line = axis.axhline(
                        float(mine["rmse_deg"].iloc[0]), color=colour, ls="--", lw=1.0
                    )
                handles.setdefault(label, line)
            units = int(rows["units"].max())
            axis.set_title(f"{protocol.replace('_', ' ')}\n({units} units)", fontsize=8.5)
            axis.set_xlabel("adaptation steps (count)")
            _log_axis(axis)
        axes[0, 0].set_ylabel(f"RMSE at {horizon_ms} ms (deg)")
        figure.legend(
            handles=list(handles.values()),
            labels=list(handles),
            loc="outside lower center",
            ncols=3,
            fontsize=7.5,
        )
        level = round(100 * confidence)
        title = (
            f"Elbow-angle forecast error at {horizon_ms} ms vs adaptation steps, means over "
            f"units, bands: {level} % CI"
        )
        figure.suptitle(f"{title}\n{note}" if note else title, fontsize=9)
    return figure
