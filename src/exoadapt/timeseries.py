"""Small helpers for per-frame series (numpy only: also imported in the pose environment)."""

from __future__ import annotations

import numpy as np


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True in a boolean array."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def uniform_grid(start: float, end: float, rate_hz: float) -> np.ndarray:
    """Times from ``start`` at ``rate_hz`` up to ``end`` (the last one not beyond it)."""
    return start + np.arange(int(np.floor((end - start) * rate_hz)) + 1) / rate_hz


def resample(t_s: np.ndarray, values: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Values (linearly interpolated) on a uniform grid at ``rate_hz`` over ``t_s``'s span."""
    t = np.asarray(t_s, dtype=np.float64)
    grid = uniform_grid(t[0], t[-1], rate_hz)
    return grid, np.interp(grid, t, np.asarray(values, dtype=np.float64))
