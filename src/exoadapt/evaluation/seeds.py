"""The trained networks compared over several training seeds (target ``meta_ablations``).

One training run per method says nothing of how far another run of the same method would
land: the study's intervals are over evaluation units for one trained network each. Here
the networks (meta-learned, pretrained, compute-matched pretrained and wall-time-matched
pretrained) are trained once per seed of ``training_seeds`` and scored on the same
evaluation set (same dataset, same demonstrations, same adaptation), and every comparison
gets an interval over seeds and units both.

The interval. Seeds and units are crossed, not nested: every seed's networks are scored on
the same units. A replicate draws ``S`` seeds and ``U`` units with replacement, each set
independently, and averages the ``S x U`` grid of per-unit scores (or of paired
differences meta minus method, which cancel what is shared within a seed and unit); the
interval is the replicates' percentiles (the pigeonhole bootstrap of Owen 2007, "The
pigeonhole bootstrap", Ann. Appl. Stat. 1(2)). It is wider than the units-only interval
exactly when the seeds disagree. Per seed the table keeps the study's own Student-t
interval over units.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from exoadapt.evaluation.settings import ADAPTED_METHODS
from exoadapt.evaluation.statistics import mean_interval

POOLED = "all"  # the seed column's value for the rows over every seed
FAIR_COLUMNS = (
    "method",
    "seed",
    "protocol",
    "horizon_ms",
    "steps",
    "seeds",
    "units",
    "rmse_deg",
    "ci_low_deg",
    "ci_high_deg",
    "meta_minus_deg",
    "meta_minus_low_deg",
    "meta_minus_high_deg",
    "interval",
)
T_OVER_UNITS = "student_t_over_units"
CROSSED_BOOTSTRAP = "crossed_bootstrap_over_seeds_and_units"


@dataclass(frozen=True)
class BootstrapInterval:
    mean: float
    low: float
    high: float


def crossed_bootstrap(
    grid: np.ndarray, samples: int, confidence: float, rng: np.random.Generator
) -> BootstrapInterval:
    """The mean of ``grid`` (seeds x units) and its percentile interval when seeds and
    units are both resampled, independently (see the module docstring)."""
    grid = np.asarray(grid, dtype=np.float64)
    if grid.ndim != 2 or 0 in grid.shape:
        raise ValueError(f"need a seeds x units grid, got shape {grid.shape}")
    if not np.all(np.isfinite(grid)):
        raise ValueError("the grid has non-finite values")
    if samples < 1:
        raise ValueError(f"bootstrap samples must be at least 1, got {samples}")
    seeds, units = grid.shape
    rows = rng.integers(0, seeds, size=(samples, seeds))
    columns = rng.integers(0, units, size=(samples, units))
    # Mean of grid[rows][:, columns] per replicate, without building the S x U copies: the
    # row draws weight each seed's row, the column draws each unit's column.
    row_weights = np.stack([np.bincount(r, minlength=seeds) for r in rows]) / seeds
    column_weights = np.stack([np.bincount(c, minlength=units) for c in columns]) / units
    replicates = np.einsum("bs,su,bu->b", row_weights, grid, column_weights)
    tail = 50.0 * (1.0 - confidence)
    low, high = np.percentile(replicates, [tail, 100.0 - tail])
    return BootstrapInterval(float(grid.mean()), float(low), float(high))


def _unit_grid(rows: pd.DataFrame) -> pd.DataFrame:
    """Per seed (index) and unit (columns) the mean RMSE in degrees of ``rows``."""
    per_unit = rows.groupby(["seed", "unit"])["rmse_rad"].mean().unstack("unit")
    return np.degrees(per_unit)


def _per_seed_rows(
    per_seed: Mapping[int, pd.DataFrame], methods: tuple[str, ...], what: str
) -> pd.DataFrame:
    """The rows of ``methods`` of every training seed's table, with its seed; a seed
    without one of them is an error naming ``what``."""
    frames = []
    for training_seed, table in per_seed.items():
        chosen = table[table["method"].isin(methods)]
        missing = sorted(set(methods) - set(chosen["method"]))
        if missing:
            raise ValueError(f"{what}training seed {training_seed}: no rows of {missing}")
        frames.append(chosen.assign(seed=int(training_seed)))
    return pd.concat(frames, ignore_index=True)


def _compared(
    name: str,
    key: tuple[str, int, int],
    grid: pd.DataFrame,
    difference: pd.DataFrame,
    confidence: float,
    samples: int,
    rng: np.random.Generator,
) -> list[dict[str, object]]:
    """One network's rows at (protocol, horizon, steps) ``key``: per seed the error and the
    paired ``difference`` (seeds x units grids) with Student-t intervals over units, then
    both over seeds and units by the crossed bootstrap. Generic column names: ``name``,
    ``difference_deg``, ``difference_low_deg``, ``difference_high_deg``."""
    protocol, horizon, steps = key

    def row(seed, seeds, units, error, paired, interval) -> dict[str, object]:
        return {
            "name": name,
            "seed": str(seed),
            "protocol": protocol,
            "horizon_ms": int(horizon),
            "steps": int(steps),
            "seeds": int(seeds),
            "units": int(units),
            "rmse_deg": error.mean,
            "ci_low_deg": error.low,
            "ci_high_deg": error.high,
            "difference_deg": paired.mean,
            "difference_low_deg": paired.low,
            "difference_high_deg": paired.high,
            "interval": interval,
        }

    rows = []
    for training_seed in grid.index:
        error = mean_interval(grid.loc[training_seed].to_numpy(), confidence)
        paired = mean_interval(difference.loc[training_seed].to_numpy(), confidence)
        rows.append(row(training_seed, 1, error.n, error, paired, T_OVER_UNITS))
    error = crossed_bootstrap(grid.to_numpy(), samples, confidence, rng)
    paired = crossed_bootstrap(difference.to_numpy(), samples, confidence, rng)
    rows.append(row(POOLED, len(grid.index), grid.shape[1], error, paired, CROSSED_BOOTSTRAP))
    return rows


def _table(
    rows: list[dict[str, object]], names: list[str], name_column: str, difference: str
) -> pd.DataFrame:
    """``_compared``'s rows as one table, in the order protocol, horizon, steps, ``names``'
    order, each seed then the pooled row; its generic columns renamed: ``name`` to
    ``name_column``, ``difference_deg`` and its bounds to ``<difference>_deg``,
    ``<difference>_low_deg``, ``<difference>_high_deg``."""
    columns = {"name": name_column}
    for suffix in ("", "_low", "_high"):
        columns[f"difference{suffix}_deg"] = f"{difference}{suffix}_deg"
    table = pd.DataFrame(rows)
    order = table.assign(
        name_order=table["name"].map({n: i for i, n in enumerate(names)}),
        pooled=table["seed"] == POOLED,
        seed_number=pd.to_numeric(table["seed"], errors="coerce"),
    ).sort_values(["protocol", "horizon_ms", "steps", "name_order", "pooled", "seed_number"])
    return table.loc[order.index].reset_index(drop=True).rename(columns=columns)


def fair_comparison(
    per_seed: Mapping[int, pd.DataFrame],
    confidence: float,
    samples: int,
    seed: int,
    methods: tuple[str, ...] = ADAPTED_METHODS,
) -> pd.DataFrame:
    """Every method of ``methods`` (adapted ones, "meta" among them): its error per
    training seed and over all of them, with the paired difference meta minus it
    (``FAIR_COLUMNS``); ``per_seed``: each seed's per-trajectory rows of those methods
    (``exoadapt.evaluation.run.PER_TRAJECTORY_COLUMNS``)."""
    if len(per_seed) < 1:
        raise ValueError("no training seed to compare")
    if "meta" not in methods:
        raise ValueError(f"the fair comparison is against meta; methods {list(methods)}")
    rows = _per_seed_rows(per_seed, methods, "")
    rng = np.random.default_rng(seed)
    out = []
    for key, scope in rows.groupby(["protocol", "horizon_ms", "steps"]):
        grids = {method: _unit_grid(scope[scope["method"] == method]) for method in methods}
        meta = grids["meta"]
        for method, grid in grids.items():
            if not (grid.index.equals(meta.index) and grid.columns.equals(meta.columns)):
                raise ValueError(f"{method} and meta are not scored on the same seeds and units")
            out += _compared(method, key, grid, meta - grid, confidence, samples, rng)
    return _table(out, list(methods), "method", "meta_minus")[list(FAIR_COLUMNS)]


DEFAULT = "default"  # the ablation column's value for the study's own meta-learned network
ABLATION_COLUMNS = (
    "ablation",
    "seed",
    "protocol",
    "horizon_ms",
    "steps",
    "seeds",
    "units",
    "rmse_deg",
    "ci_low_deg",
    "ci_high_deg",
    "minus_default_deg",
    "minus_default_low_deg",
    "minus_default_high_deg",
    "interval",
)


def ablation_comparison(
    default: Mapping[int, pd.DataFrame],
    ablated: Mapping[str, Mapping[int, pd.DataFrame]],
    confidence: float,
    samples: int,
    seed: int,
) -> pd.DataFrame:
    """Each ablated meta-learned network against the default one of the same training
    seed (``ABLATION_COLUMNS``: per seed, and over seeds and units as in
    ``fair_comparison``); ``default`` and each of ``ablated``: per training seed the
    per-trajectory rows with the (ablated) network as method ``meta``."""
    networks = {DEFAULT: _per_seed_rows(default, ("meta",), f"{DEFAULT}, ")}
    for name, per_seed in ablated.items():
        if set(per_seed) != set(default):
            raise ValueError(
                f"ablation {name}: trained with seeds {sorted(per_seed)}, the default with "
                f"{sorted(default)}"
            )
        networks[name] = _per_seed_rows(per_seed, ("meta",), f"ablation {name}, ")
    rng = np.random.default_rng(seed)
    out = []
    keys = ["protocol", "horizon_ms", "steps"]
    grouped = {name: dict(tuple(rows.groupby(keys))) for name, rows in networks.items()}
    for key, base_rows in grouped[DEFAULT].items():
        base = _unit_grid(base_rows)
        for name in networks:
            if key not in grouped[name]:
                where = dict(zip(keys, key, strict=True))
                raise ValueError(f"ablation {name}: not scored at {where}")
            grid = _unit_grid(grouped[name][key])
            if not (grid.index.equals(base.index) and grid.columns.equals(base.columns)):
                raise ValueError(f"ablation {name}: not scored on the default's units")
            out += _compared(name, key, grid, grid - base, confidence, samples, rng)
    return _table(out, list(networks), "ablation", "minus_default")[list(ABLATION_COLUMNS)]
