"""The evaluation's table, headline comparison and figure, from the per-trajectory scores.

- ``summarise``: per protocol, method, steps and horizon, the mean RMSE in degrees over
  units (a person on a task; arms averaged first) with its Student-t interval.
- ``headline``: on one protocol, horizon and step count (by default unseen task and user,
  100 ms, 5 steps), the meta-learned network against each baseline, as paired per-unit
  differences with their interval. "Beats" is said twice: by the means, and by the
  interval of the difference lying wholly below zero.
- ``plot_evaluation``: error against adaptation steps (top row, the headline horizon) and
  against horizon (bottom row, the headline steps), one column per protocol.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from exoadapt.evaluation.seeds import DEFAULT, POOLED
from exoadapt.evaluation.settings import (
    ADAPTED_METHODS,
    MATCHED_METHOD,
    METHODS,
    SCORED_PROTOCOLS,
    EvaluationSettings,
)
from exoadapt.evaluation.statistics import mean_interval, unit_means

SUMMARY_COLUMNS = (
    "protocol",
    "method",
    "steps",
    "horizon_ms",
    "units",
    "trajectories",
    "rmse_deg",
    "ci_low_deg",
    "ci_high_deg",
)
LABELS = {
    "meta": "meta-learned (MAML)",
    "pretrain_finetune": "pretrain + fine-tune",
    "pretrain_matched_finetune": "pretrain (compute-matched) + fine-tune",
    "pretrain_walltime_finetune": "pretrain (wall-time-matched) + fine-tune",
    "scratch": "from scratch on the demo",
    "promp": "ProMP conditioning",
    "zero_order_hold": "zero-order hold",
    "constant_velocity": "constant velocity",
}


def summarise(per_trajectory: pd.DataFrame, confidence: float) -> pd.DataFrame:
    rows = []
    keys = ["protocol", "method", "steps", "horizon_ms"]
    for (protocol, method, steps, horizon), group in per_trajectory.groupby(keys, sort=True):
        _, means = unit_means(np.degrees(group["rmse_rad"].to_numpy()), group["unit"].tolist())
        interval = mean_interval(means, confidence)
        rows.append(
            {
                "protocol": protocol,
                "method": method,
                "steps": int(steps),
                "horizon_ms": int(horizon),
                "units": interval.n,
                "trajectories": len(group),
                "rmse_deg": interval.mean,
                "ci_low_deg": interval.low,
                "ci_high_deg": interval.high,
            }
        )
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def _unit_scores(per_trajectory: pd.DataFrame, method: str, steps: int) -> pd.Series:
    chosen = per_trajectory[
        (per_trajectory["method"] == method) & (per_trajectory["steps"] == steps)
    ]
    if chosen.empty:
        raise ValueError(f"no scores of {method} at {steps} steps")
    return np.degrees(chosen.groupby("unit")["rmse_rad"].mean())


def baseline_steps(per_trajectory: pd.DataFrame, method: str, steps: int) -> int:
    """The steps a baseline is compared at: the same as the meta network's for the other
    adapted method, its only entry otherwise."""
    if method in ADAPTED_METHODS:
        return steps
    theirs = per_trajectory.loc[per_trajectory["method"] == method, "steps"]
    if theirs.empty:
        raise ValueError(f"no scores of {method}")
    return int(theirs.iloc[0])


def headline(
    per_trajectory: pd.DataFrame, settings: EvaluationSettings, protocol: str | None = None
) -> dict[str, Any]:
    """The comparison on ``protocol`` (default: the settings' headline protocol)."""
    protocol = protocol or settings.headline_protocol
    scope = per_trajectory[
        (per_trajectory["protocol"] == protocol)
        & (per_trajectory["horizon_ms"] == settings.headline_horizon_ms)
    ]
    if scope.empty:
        raise ValueError(f"no trajectory of protocol {protocol} to compare on")
    steps = settings.headline_steps
    meta = _unit_scores(scope, "meta", steps)
    comparisons = {}
    # Against every baseline; the compute-matched one only where it was scored (it needs a
    # training run of its own), every other one must be there.
    scored = set(scope["method"])
    for method in METHODS:
        if method == "meta" or (method == MATCHED_METHOD and method not in scored):
            continue
        their_steps = baseline_steps(scope, method, steps)
        theirs = _unit_scores(scope, method, their_steps).reindex(meta.index)
        difference = mean_interval((meta - theirs).to_numpy(), settings.confidence)
        comparisons[method] = {
            "steps": their_steps,
            "rmse_deg": asdict(mean_interval(theirs.to_numpy(), settings.confidence)),
            "meta_minus_baseline_deg": asdict(difference),
            "meta_lower_mean": bool(difference.mean < 0),
            "meta_lower_ci": bool(difference.high < 0),
        }
    return {
        "protocol": protocol,
        "horizon_ms": settings.headline_horizon_ms,
        "steps": steps,
        "confidence": settings.confidence,
        "units": int(meta.size),
        "meta_rmse_deg": asdict(mean_interval(meta.to_numpy(), settings.confidence)),
        "baselines": comparisons,
        "meta_beats_every_baseline": all(c["meta_lower_mean"] for c in comparisons.values()),
        "meta_beats_every_baseline_ci": all(c["meta_lower_ci"] for c in comparisons.values()),
    }


def headline_lines(document: Mapping[str, Any]) -> list[str]:
    """The headline in words, one line per baseline (for logs and notes)."""
    meta = document["meta_rmse_deg"]
    lines = [
        f"{document['protocol']}, {document['horizon_ms']} ms, meta + {document['steps']} "
        f"steps: {meta['mean']:.3f} deg [{meta['low']:.3f}, {meta['high']:.3f}] over "
        f"{document['units']} units"
    ]
    for method, c in document["baselines"].items():
        d, r = c["meta_minus_baseline_deg"], c["rmse_deg"]
        verdict = (
            "beats" if c["meta_lower_ci"] else "lower mean" if c["meta_lower_mean"] else "LOSES"
        )
        lines.append(
            f"  vs {method} ({c['steps']} steps) {r['mean']:.3f} deg: difference "
            f"{d['mean']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}] -> {verdict}"
        )
    return lines


def plot_evaluation(
    summary: pd.DataFrame,
    settings: EvaluationSettings,
    path: str | Path,
    dpi: int,
    image_format: str = "png",
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    protocols = [p for p in SCORED_PROTOCOLS if p in set(summary["protocol"])]
    figure, axes = plt.subplots(
        2, len(protocols), figsize=(4.2 * len(protocols), 7.2), squeeze=False, sharey="row"
    )
    colours = dict(zip(METHODS, plt.get_cmap("tab10").colors, strict=False))
    for column, protocol in enumerate(protocols):
        rows = summary[summary["protocol"] == protocol]
        top, bottom = axes[0, column], axes[1, column]
        at_horizon = rows[rows["horizon_ms"] == settings.headline_horizon_ms]
        for method in METHODS:
            mine = at_horizon[at_horizon["method"] == method].sort_values("steps")
            if mine.empty:
                continue
            if method in ADAPTED_METHODS:
                top.plot(
                    mine["steps"],
                    mine["rmse_deg"],
                    "o-",
                    ms=3,
                    color=colours[method],
                    label=LABELS[method],
                )
                top.fill_between(
                    mine["steps"],
                    mine["ci_low_deg"],
                    mine["ci_high_deg"],
                    color=colours[method],
                    alpha=0.2,
                    lw=0,
                )
            else:
                value = float(mine["rmse_deg"].iloc[0])
                top.axhline(value, color=colours[method], ls="--", lw=1, label=LABELS[method])
            if method in ADAPTED_METHODS:
                chosen = rows[
                    (rows["method"] == method) & (rows["steps"] == settings.headline_steps)
                ]
            else:
                chosen = rows[rows["method"] == method]
            chosen = chosen.sort_values("horizon_ms")
            bottom.errorbar(
                chosen["horizon_ms"],
                chosen["rmse_deg"],
                yerr=[
                    chosen["rmse_deg"] - chosen["ci_low_deg"],
                    chosen["ci_high_deg"] - chosen["rmse_deg"],
                ],
                fmt="o-",
                ms=3,
                capsize=2,
                color=colours[method],
                label=LABELS[method],
            )
        units = int(at_horizon["units"].max()) if not at_horizon.empty else 0
        top.set_title(f"{protocol.replace('_', ' ')} ({units} units)", fontsize=9)
        top.set_xlabel("adaptation steps on the demonstration")
        bottom.set_xlabel("forecast horizon (ms)")
        bottom.set_yscale("log")
        top.set_yscale("log")
    axes[0, 0].set_ylabel(f"RMSE at {settings.headline_horizon_ms} ms (deg)")
    axes[1, 0].set_ylabel(f"RMSE (deg), adapted {settings.headline_steps} steps")
    axes[0, -1].legend(fontsize=7, loc="upper right")
    level = round(100 * settings.confidence)
    figure.suptitle(f"Elbow-angle forecast error, means over units with {level} % CIs", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=dpi, format=image_format)
    plt.close(figure)


def plot_meta_ablations(
    fair: pd.DataFrame,
    ablations: pd.DataFrame,
    settings: EvaluationSettings,
    path: str | Path,
    dpi: int,
    image_format: str = "png",
) -> None:
    """Target meta_ablations' figure: at the headline's horizon and steps, per protocol,
    every other network's error minus the default meta-learned network's of the same
    training seed (right of zero: worse than meta-learning), over all seeds with its
    interval (a bar) and per seed (ticks). ``fair`` and ``ablations``: the tables of
    ``exoadapt.evaluation.seeds``."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    def at_headline(table: pd.DataFrame) -> pd.DataFrame:
        return table[
            (table["horizon_ms"] == settings.headline_horizon_ms)
            & (table["steps"] == settings.headline_steps)
        ]

    # One layout for both tables: (label, protocol, seed, difference, low, high).
    rows = []
    for r in at_headline(fair[fair["method"] != "meta"]).itertuples(index=False):
        # The fair table holds meta minus the method: turn it round.
        low, high = -r.meta_minus_high_deg, -r.meta_minus_low_deg
        rows.append((LABELS[r.method], r.protocol, r.seed, -r.meta_minus_deg, low, high))
    for r in at_headline(ablations[ablations["ablation"] != DEFAULT]).itertuples(index=False):
        label = f"ablation: {r.ablation.replace('_', ' ')}"
        low, high = r.minus_default_low_deg, r.minus_default_high_deg
        rows.append((label, r.protocol, r.seed, r.minus_default_deg, low, high))
    points = pd.DataFrame(rows, columns=["label", "protocol", "seed", "d", "low", "high"])
    if points.empty:
        raise ValueError("nothing to plot at the headline's horizon and steps")
    protocols = [p for p in SCORED_PROTOCOLS if p in set(points["protocol"])]
    labels = list(dict.fromkeys(points["label"]))
    size = (3.6 * len(protocols), 0.45 * len(labels) + 1.6)
    figure, axes = plt.subplots(1, len(protocols), figsize=size, sharey=True, squeeze=False)
    for axis, protocol in zip(axes[0], protocols, strict=True):
        mine = points[points["protocol"] == protocol]
        for y, label in enumerate(labels):
            of = mine[mine["label"] == label]
            pooled = of[of["seed"] == POOLED]
            if not pooled.empty:
                p = pooled.iloc[0]
                axis.plot([p.low, p.high], [y, y], color="0.2", lw=2.5, solid_capstyle="butt")
                axis.plot(p.d, y, "o", color="0.2", ms=5)
            seeds = of[of["seed"] != POOLED]
            axis.plot(seeds["d"], [y] * len(seeds), "|", color="tab:blue", ms=9, mew=1.2)
        axis.axvline(0.0, color="0.5", lw=0.8, ls="--")
        axis.set_title(protocol.replace("_", " "), fontsize=9)
        axis.set_xlabel("minus the meta-learned network (deg)")
    axes[0, 0].set_yticks(range(len(labels)), labels, fontsize=8)
    axes[0, 0].invert_yaxis()
    level = round(100 * settings.confidence)
    figure.suptitle(
        f"RMSE at {settings.headline_horizon_ms} ms after {settings.headline_steps} steps: "
        f"over seeds and units with {level} % intervals (bars), each seed (ticks)",
        fontsize=9,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=dpi, format=image_format)
    plt.close(figure)
