"""Elbow trajectories from the retargeted clips: the long table, and every trajectory that
did not make it with the reason why.

A trajectory ``xi = {(q_k, dq_k)}`` is one arm of one clip, at the retargeted tables' rate:
only the arms the performer used (``arms_performed`` where the clip records it, as the
synthetic library does for handedness; otherwise the task's arms).

``q`` is the retargeted elbow angle. ``dq`` is its *causal* velocity, the backward
difference ``dq_k = (q_k - q_{k-1}) * rate_hz`` (``causal_velocity``), not the retargeted
table's velocity column: that one is a centred Savitzky-Golay derivative, which looks half
its window (about 0.1 s) into the future. The network predicts the angle ahead from windows
of (q, dq), and on the exoskeleton only past samples exist, so its input may hold nothing
that depends on a later sample. The table's first row has no sample before it and gives no
dq: a trajectory starts at the table's second row, ``k`` counting from 0 there and ``t``
the table's own times (so one sample fewer than the table).

A trajectory is dropped, never trimmed or repaired, when

- ``no_task_label``: the clip has no task, or one not in the catalogue (every arm of it);
- ``nan``: any q of the table is not finite, the first row (which the first dq reads)
  included: an unsolved frame of the retargeting;
- ``too_short``: fewer than ``min_samples`` samples (those kept, after the first row);
- ``implausible_velocity``: some |dq| above ``max_velocity_rad_s`` (see settings).

The first rule that applies is the reason; each comes with a detail that says the numbers.
The angle is checked for NaN before any dq is looked at, so an unsolved frame is reported
as ``nan`` at its own time, never as the velocity its difference would give.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from exoadapt.catalogue.tasks import TaskCatalogue
from exoadapt.dataset.contract import ARMS, SORT_KEYS, TRAJECTORY_COLUMNS, empty_table
from exoadapt.dataset.settings import DatasetSettings
from exoadapt.errors import InputError
from exoadapt.motion.clip import ClipMeta

DROP_REASONS = ("no_task_label", "nan", "too_short", "implausible_velocity")


@dataclass(frozen=True)
class ClipRecording:
    """One retargeted clip as the dataset reads it: its metadata and its elbow table
    (exoadapt.retarget.contract.TABLE_COLUMNS)."""

    source: str
    clip: str
    meta: ClipMeta
    table: pd.DataFrame

    @property
    def label(self) -> str:
        return f"{self.source}/{self.clip}"


@dataclass(frozen=True)
class Dropped:
    trajectory: str  # {source}/{clip}/{arm}
    clip: str  # {source}/{clip}
    arm: str
    reason: str  # one of DROP_REASONS
    detail: str


@dataclass(frozen=True)
class Trajectories:
    frame: pd.DataFrame  # TRAJECTORY_COLUMNS, sorted by (trajectory, k)
    dropped: tuple[Dropped, ...]  # sorted by trajectory

    @property
    def count(self) -> int:
        return int(self.frame["trajectory"].nunique())


def performed_arms(meta: ClipMeta, task_sides: Sequence[str], label: str) -> tuple[str, ...]:
    """The arms a clip's performer used, in ARMS order."""
    arms = meta.extra.get("arms_performed", list(task_sides))
    if not isinstance(arms, list) or not arms or any(arm not in ARMS for arm in arms):
        raise InputError(label, f"arms_performed must list some of {ARMS}, got {arms!r}", "meta")
    return tuple(arm for arm in ARMS if arm in arms)


def check_rate(table: pd.DataFrame, rate_hz: float, label: str) -> None:
    """The table must be on the dataset grid: k/rate from the clip's start."""
    steps = np.diff(table["t"].to_numpy())
    if not np.allclose(steps, 1.0 / rate_hz, rtol=1e-6, atol=1e-9):
        raise InputError(
            label,
            f"samples are {np.median(steps):g} s apart, not 1/{rate_hz:g} Hz: the retargeting "
            "and the dataset must share retarget.rate_hz",
            "t",
        )


def causal_velocity(q: np.ndarray, rate_hz: float) -> np.ndarray:
    """The backward difference ``(q[k] - q[k - 1]) * rate_hz`` for k = 1 .. len(q) - 1: one
    value fewer than ``q``, each from that sample and the one before it only. A NaN angle
    makes both differences that read it NaN."""
    q = np.asarray(q, dtype=float)
    return np.diff(q) * rate_hz


def quality_problem(
    q: np.ndarray, dq: np.ndarray, t: np.ndarray, settings: DatasetSettings
) -> tuple[str, str] | None:
    """(reason, detail) for a trajectory that must be dropped, or None to keep it. ``q`` and
    ``t`` are the table's whole columns: the trajectory is their samples from the second on,
    with ``dq = causal_velocity(q)``."""
    bad = ~np.isfinite(q)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        return (
            "nan",
            f"{int(bad.sum())} of {len(q)} samples not finite, the first at t={t[first]:.2f} s",
        )
    samples = max(len(q) - 1, 0)
    if samples < settings.min_samples:
        return (
            "too_short",
            f"{samples} samples ({samples / settings.rate_hz:.2f} s), fewer than "
            f"min_samples {settings.min_samples}",
        )
    speed = np.abs(dq)
    fastest = int(np.argmax(speed))
    if speed[fastest] > settings.max_velocity_rad_s:
        return (
            "implausible_velocity",
            f"|dq| {speed[fastest]:.2f} rad/s at t={t[1:][fastest]:.2f} s exceeds "
            f"max_velocity_rad_s {settings.max_velocity_rad_s:g}",
        )
    return None


def clip_trajectories(
    recording: ClipRecording, tasks: TaskCatalogue, settings: DatasetSettings
) -> tuple[list[pd.DataFrame], list[Dropped]]:
    """The kept trajectories of one clip (one frame per arm) and the dropped ones."""
    label = recording.label
    meta = recording.meta
    if meta.task is None or meta.task not in tasks.ids:
        detail = (
            "the clip has no task"
            if meta.task is None
            else f"task {meta.task!r} is not in the catalogue"
        )
        return [], [Dropped(f"{label}/{arm}", label, arm, "no_task_label", detail) for arm in ARMS]
    task = tasks[meta.task]
    table = recording.table
    check_rate(table, settings.rate_hz, label)
    t = table["t"].to_numpy(dtype=float)
    kept, dropped = [], []
    for arm in performed_arms(meta, task.sides, label):
        trajectory = f"{label}/{arm}"
        q = table[f"elbow_{arm}_rad"].to_numpy(dtype=float)
        # The first row only serves the first difference: the trajectory starts after it.
        dq = causal_velocity(q, settings.rate_hz)
        problem = quality_problem(q, dq, t, settings)
        if problem is not None:
            dropped.append(Dropped(trajectory, label, arm, *problem))
            continue
        kept.append(
            pd.DataFrame(
                {
                    "trajectory": trajectory,
                    "task": task.id,
                    "category": task.category,
                    "performer": meta.performer,
                    "clip": label,
                    "arm": arm,
                    "k": np.arange(len(dq), dtype=np.int32),
                    "t": t[1:],
                    "q": q[1:],
                    "dq": dq,
                }
            )
        )
    return kept, dropped


def collect_trajectories(
    recordings: Iterable[ClipRecording], tasks: TaskCatalogue, settings: DatasetSettings
) -> Trajectories:
    """Every clip's trajectories in one long table (TRAJECTORY_COLUMNS), and the dropped."""
    frames: list[pd.DataFrame] = []
    dropped: list[Dropped] = []
    for recording in recordings:
        kept, lost = clip_trajectories(recording, tasks, settings)
        frames.extend(kept)
        dropped.extend(lost)
    frame = pd.concat(frames, ignore_index=True) if frames else empty_table(TRAJECTORY_COLUMNS)
    frame = frame.astype(TRAJECTORY_COLUMNS).sort_values(SORT_KEYS, ignore_index=True)
    return Trajectories(frame=frame, dropped=tuple(sorted(dropped, key=lambda d: d.trajectory)))
