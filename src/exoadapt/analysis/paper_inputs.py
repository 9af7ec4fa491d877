"""The paper figures' inputs (``exoadapt.analysis.paper_figures``) and reading them from the
study's outputs: trial traces from session telemetry (or from a decoded real recording)
and the policy features of every subject and task."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from exoadapt.analysis.style import SIMULATED_NOTE
from exoadapt.control.runner import SessionPaths
from exoadapt.control.telemetry import read_telemetry
from exoadapt.errors import InputError
from exoadapt.io import load_npz_arrays
from exoadapt.subjects.recorded import RECORDED_TABLE

POLICY_FILE = "{arm}.npz"  # in a unit's policies/ folder (rule subject_policies)


@dataclass(frozen=True)
class TrialTrace:
    """One scored trial: the reference the controller tracked and the measured angle."""

    label: str
    t_s: np.ndarray
    q_reference_rad: np.ndarray
    q_rad: np.ndarray
    rms_error_rad: float
    recorded: bool = False  # decoded from a real rig's recording, not the twin's

    def __post_init__(self) -> None:
        shapes = {np.shape(self.t_s), np.shape(self.q_reference_rad), np.shape(self.q_rad)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ValueError(f"trial {self.label}: t, q_reference and q must be 1-D, one length")


@dataclass(frozen=True)
class TaskTrials:
    """The scored trials of one subject's arm on one task."""

    task_index: int
    task_label: str
    subject: str
    arm: str
    trials: tuple[TrialTrace, ...]

    @property
    def mean_rms_error_rad(self) -> float:
        """The mean over trials of each trial's RMS error (the study's unit measure)."""
        return float(np.mean([trial.rms_error_rad for trial in self.trials]))


def trace_from_telemetry(label: str, telemetry: pd.DataFrame) -> TrialTrace:
    """A trace from a session's telemetry (``t, q, q_reference, status``): the cycles that
    ran with a reference."""
    tracking = telemetry[(telemetry["status"] == "run") & telemetry["q_reference"].notna()]
    return _trace(
        label,
        tracking["t"].to_numpy(float),
        tracking["q_reference"].to_numpy(float),
        tracking["q"].to_numpy(float),
    )


def _trace(
    label: str, t: np.ndarray, reference: np.ndarray, q: np.ndarray, recorded: bool = False
) -> TrialTrace:
    if t.size < 2:
        raise ValueError(f"trial {label} never tracked a reference")
    error = reference - q
    return TrialTrace(label, t, reference, q, float(np.sqrt(np.mean(error**2))), recorded)


def trial_trace(folder: Path, label: str) -> TrialTrace:
    """Reference and measured elbow angle of one session while it tracked."""
    recorded = folder / RECORDED_TABLE
    try:
        if recorded.is_file():  # a real session: commanded against measured position
            replies = pd.read_parquet(recorded)
            tracking = replies[replies["enabled"] & (replies["command_kp"] > 0)]
            t = tracking["timestamp"].to_numpy(float)
            return _trace(
                label,
                t - t[0] if t.size else t,
                tracking["command_position"].to_numpy(float),
                tracking["q"].to_numpy(float),
                recorded=True,
            )
        return trace_from_telemetry(label, read_telemetry(SessionPaths(folder).telemetry))
    except ValueError as error:
        raise InputError(folder, str(error)) from None


def figure_arm(sides: Sequence[str]) -> str:
    """The arm a task's figures show: the right elbow (the paper's) when the task uses it."""
    return "right" if "right" in sides else sides[0]


def task_trials(
    trials_dir: Path,
    subject: str,
    task_index: int,
    task_label: str,
    arm: str,
    labels: Sequence[str],
) -> TaskTrials:
    """The scored trials of one subject, task and arm."""
    return TaskTrials(
        task_index=task_index,
        task_label=task_label,
        subject=subject,
        arm=arm,
        trials=tuple(trial_trace(trials_dir / arm / label, label) for label in labels),
    )


def source_note(traces: Sequence[TaskTrials]) -> str:
    """What a figure of these trials shows: the twin's sessions, a rig's, or both."""
    recorded = {trace.recorded for task in traces for trace in task.trials}
    if recorded == {True}:
        return "recorded sessions"
    return SIMULATED_NOTE if recorded == {False} else f"{SIMULATED_NOTE} and recorded sessions"


@dataclass(frozen=True)
class PolicySamples:
    """Policy features of several subjects and tasks: one row per adapted policy."""

    features: np.ndarray  # (n, d)
    subjects: tuple[str, ...]
    tasks: tuple[str, ...]


def policy_samples(
    policy_dirs: Mapping[tuple[str, str], Path], arm: str, key: str = "parameter_change"
) -> PolicySamples:
    """Every unit's policies of ``arm``, one per scored trial (units without that arm are
    skipped)."""
    rows, subjects, tasks = [], [], []
    for (subject, task), folder in policy_dirs.items():
        path = Path(folder) / POLICY_FILE.format(arm=arm)
        if not path.is_file():
            continue
        values = load_npz_arrays(path, keys=("parameter_change", "encoder_mean"))[key]
        if values.ndim != 2:
            raise InputError(path, f"{key} must hold one row per policy, got {values.shape}")
        rows.append(values)
        subjects += [subject] * len(values)
        tasks += [task] * len(values)
    if not rows:
        raise ValueError(f"no policy samples of the {arm} arm")
    widths = {len(r[0]) for r in rows}
    if len(widths) != 1:
        raise ValueError(f"policy features of different sizes {sorted(widths)}: one model each")
    return PolicySamples(np.concatenate(rows).astype(np.float64), tuple(subjects), tuple(tasks))
