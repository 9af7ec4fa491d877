"""Means with confidence intervals over independent units (DESIGN section 5).

A unit is one person doing one task (``TrajectoryInfo.unit``): both arms of it are one
observation, averaged first, since they are not independent. The interval is Student's t
on the unit means; a comparison of two methods is the t interval of their paired
per-unit differences (the same units, so the between-person spread cancels).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Interval:
    mean: float
    low: float
    high: float
    n: int  # units


def mean_interval(values: Sequence[float] | np.ndarray, confidence: float) -> Interval:
    """The mean of ``values`` and its two-sided Student-t interval (NaN bounds for n < 2)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        raise ValueError("no values to average")
    if not np.all(np.isfinite(values)):
        raise ValueError("values must be finite")
    mean = float(values.mean())
    if values.size < 2:
        return Interval(mean, float("nan"), float("nan"), int(values.size))
    half = stats.t.ppf(0.5 + confidence / 2, values.size - 1) * stats.sem(values)
    return Interval(mean, mean - float(half), mean + float(half), int(values.size))


def unit_means(values: np.ndarray, units: Sequence[str]) -> tuple[tuple[str, ...], np.ndarray]:
    """Per unit (sorted), the mean of its trajectories' values."""
    values = np.asarray(values, dtype=np.float64)
    labels = np.asarray(units)
    names = tuple(sorted(set(units)))
    return names, np.array([values[labels == name].mean() for name in names])
