"""Input windows and targets cut from the shards (DESIGN sections 1.4 and 5).

A window is ``window`` consecutive samples of (q, dq) of one trajectory, in one split; its
target is the elbow angle ``horizon`` samples after the window's last sample, in the same
trajectory and split. So a window with its target spans ``window + horizon`` consecutive
rows that share trajectory and split, with k rising by one: it never crosses a trajectory,
nor the boundary between a trajectory's support and query parts.

Inputs are normalised with the manifest's statistics (computed on meta-training rows
only), q and dq separately: ``x[..., 0] = (q - q_mean) / q_std``, ``x[..., 1] =
(dq - dq_mean) / dq_std``. The target ``y`` is the normalised angle at k_last + horizon
(the scale of ``x[..., 0]``); ``y_rad`` is the same target in radians, for scoring.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch

from exoadapt.dataset.contract import SORT_KEYS, SPLITS
from exoadapt.errors import InputError

MANIFEST_NAME = "manifest.json"


def manifest_value(manifest: Mapping[str, Any], *keys: str) -> Any:
    """``manifest[keys[0]][keys[1]]...``; a missing key is an InputError naming its path."""
    value: Any = manifest
    for depth, key in enumerate(keys):
        if not isinstance(value, Mapping) or key not in value:
            raise InputError(MANIFEST_NAME, "missing key", ".".join(keys[: depth + 1]))
        value = value[key]
    return value


@dataclass(frozen=True)
class WindowSpec:
    """Samples per input window and how many steps ahead the target lies."""

    window: int  # samples of (q, dq) per input window (dT + 1)
    horizon: int  # steps ahead of the window's last sample; 1 = next step

    def __post_init__(self) -> None:
        if self.window < 1 or self.horizon < 1:
            raise ValueError(
                f"window and horizon must be at least 1, got {self.window}, {self.horizon}"
            )

    @property
    def span(self) -> int:
        """Rows a window and its target cover."""
        return self.window + self.horizon

    @classmethod
    def from_manifest(cls, manifest: Mapping[str, Any]) -> WindowSpec:
        window, horizon = manifest_value(manifest, "window"), manifest_value(manifest, "horizon")
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (window, horizon)):
            raise InputError(
                MANIFEST_NAME,
                f"window and horizon must be integers, got {window!r} and {horizon!r}",
            )
        try:
            return cls(window, horizon)
        except ValueError as error:
            raise InputError(MANIFEST_NAME, str(error)) from None


@dataclass(frozen=True)
class Normalisation:
    """Affine scaling of q (rad) and dq (rad/s) to zero mean and unit spread."""

    q_mean: float
    q_std: float
    dq_mean: float
    dq_std: float

    def __post_init__(self) -> None:
        values = (self.q_mean, self.q_std, self.dq_mean, self.dq_std)
        if not np.all(np.isfinite(values)) or self.q_std <= 0 or self.dq_std <= 0:
            raise ValueError(f"normalisation needs finite means and positive stds, got {values}")

    @classmethod
    def from_manifest(cls, manifest: Mapping[str, Any]) -> Normalisation:
        numbers = {}
        for signal in ("q", "dq"):
            for statistic in ("mean", "std"):
                value = manifest_value(manifest, "normalisation", signal, statistic)
                if not isinstance(value, int | float) or isinstance(value, bool):
                    raise InputError(
                        MANIFEST_NAME,
                        f"not a number: {value!r}",
                        f"normalisation.{signal}.{statistic}",
                    )
                numbers[f"{signal}_{statistic}"] = float(value)
        try:
            return cls(**numbers)
        except ValueError as error:
            raise InputError(MANIFEST_NAME, str(error), "normalisation") from None

    def features(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(..., 2) float32: normalised angle, normalised velocity (any leading shape)."""
        angle = self.angle(q)
        out = np.empty((*angle.shape, 2), dtype=np.float32)  # cast on assignment, as astype
        out[..., 0] = angle
        out[..., 1] = (np.asarray(dq, dtype=np.float64) - self.dq_mean) / self.dq_std
        return out

    def angle(self, q_rad: np.ndarray) -> np.ndarray:
        return (np.asarray(q_rad, dtype=np.float64) - self.q_mean) / self.q_std

    def angle_rad(self, q_normalised: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Back from the normalised angle (e.g. a prediction) to radians."""
        return q_normalised * self.q_std + self.q_mean


def window_starts(frame: pd.DataFrame, spec: WindowSpec) -> dict[str, np.ndarray]:
    """Per split, the positions (0-based rows of ``frame`` as given) where a window with its
    target can start: rows ``s .. s + span - 1`` share trajectory and split, k rising by
    one. Sorted ascending; int64."""
    trajectory = frame["trajectory"].to_numpy()
    split = frame["split"].to_numpy()
    k = frame["k"].to_numpy(dtype=np.int64)
    rows = len(frame)
    if rows == 0:
        return {name: np.zeros(0, dtype=np.int64) for name in SPLITS}
    # A new run of rows starts wherever trajectory or split changes or k does not step by 1.
    breaks = np.ones(rows, dtype=bool)
    breaks[1:] = (trajectory[1:] != trajectory[:-1]) | (split[1:] != split[:-1]) | (np.diff(k) != 1)
    run_start = np.flatnonzero(breaks)
    run_end = np.append(run_start[1:], rows)  # exclusive
    rows_left = np.repeat(run_end, run_end - run_start) - np.arange(rows)
    valid = rows_left >= spec.span
    return {name: np.flatnonzero(valid & (split == name)).astype(np.int64) for name in SPLITS}


@dataclass(frozen=True)
class WindowArrays:
    """One frame's rows ready for cutting windows: normalised features, targets, starts."""

    features: np.ndarray  # (N, 2) float32
    target: np.ndarray  # (N,) float32, normalised q
    target_rad: np.ndarray  # (N,) float32, q in rad
    k: np.ndarray  # (N,) int64
    starts: Mapping[str, np.ndarray]  # split -> valid window starts (positions)
    spec: WindowSpec

    @classmethod
    def of(cls, frame: pd.DataFrame, spec: WindowSpec, normalisation: Normalisation):
        frame = frame.sort_values(SORT_KEYS, ignore_index=True, kind="stable")
        q = frame["q"].to_numpy(dtype=np.float64)
        return cls(
            features=normalisation.features(q, frame["dq"].to_numpy(dtype=np.float64)),
            target=normalisation.angle(q).astype(np.float32),
            target_rad=q.astype(np.float32),
            k=frame["k"].to_numpy(dtype=np.int64),
            starts=window_starts(frame, spec),
            spec=spec,
        )

    def cut(self, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """x (n, window, 2), y (n,), y_rad (n,), k of each target (n,) for these starts."""
        starts = np.asarray(starts, dtype=np.int64)
        x = self.features[starts[:, None] + np.arange(self.spec.window)]
        target = starts + self.spec.window - 1 + self.spec.horizon
        return x, self.target[target], self.target_rad[target], self.k[target]


@dataclass(frozen=True)
class Windows:
    """Every window of one part of a trajectory, as tensors."""

    x: torch.Tensor  # (N, window, 2) float32, normalised (q, dq)
    y: torch.Tensor  # (N,) float32, normalised q at k_last + horizon
    y_rad: torch.Tensor  # (N,) float32, the same target in rad
    target_k: torch.Tensor  # (N,) int64, k of each target sample

    def __len__(self) -> int:
        return int(self.y.shape[0])


@dataclass(frozen=True)
class TrajectoryWindows:
    """An evaluation trajectory cut for adaptation (support part: the demonstration) and
    scoring (query part), with the support part's whole normalised sequence for an encoder
    that reads a trajectory."""

    trajectory: str
    support: Windows
    query: Windows
    support_sequence: torch.Tensor  # (L_support, 2) float32, normalised (q, dq)


def trajectory_windows(
    frame: pd.DataFrame, spec: WindowSpec, normalisation: Normalisation
) -> TrajectoryWindows:
    """All windows of one trajectory's support rows and of its query rows. Pass another
    ``WindowSpec`` (e.g. a longer horizon) to score multi-step predictions."""
    names = frame["trajectory"].unique()
    if len(names) != 1:
        raise ValueError(f"one trajectory at a time, got {len(names)}: {list(names)[:3]}")
    arrays = WindowArrays.of(frame, spec, normalisation)
    parts = {}
    for split in SPLITS:
        x, y, y_rad, k = arrays.cut(arrays.starts[split])
        parts[split] = Windows(
            torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(y_rad), torch.from_numpy(k)
        )
    ordered = frame.sort_values(SORT_KEYS, kind="stable")
    support = (ordered["split"] == "support").to_numpy()
    return TrajectoryWindows(
        trajectory=str(names[0]),
        support=parts["support"],
        query=parts["query"],
        support_sequence=torch.from_numpy(arrays.features[support].copy()),
    )
