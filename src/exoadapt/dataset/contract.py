"""The dataset contract: results/dataset/ (DESIGN section 4).

- ``trajectories.parquet``: the long table of every kept elbow trajectory
  ``xi = {(q_k, dq_k)}`` at the dataset rate, one row per sample: ``TRAJECTORY_COLUMNS``.
  A trajectory is one arm of one retargeted clip (``trajectory`` = ``{source}/{clip}/{arm}``).
  ``dq`` is causal, the backward difference ``(q_k - q_{k-1}) * rate_hz`` of the
  trajectory's own angle: the network's input windows may hold only the past, as on the
  exoskeleton, and the retargeted table's velocity is a centred derivative that looks ahead.
  The table's first row has no past and is left out, so a trajectory has one sample fewer
  than its retargeted table and its ``t`` starts at the table's second time
  (``trajectories``).
- ``shards/{partition}/{task}.parquet``: the same rows for one task and partition, with
  ``split`` (support or query) and ``protocol`` (see ``PROTOCOLS``): ``SHARD_COLUMNS``.
  ``k`` stays the trajectory's sample number; where a trajectory is split in time the gap
  between its support and query is left out (``splits``).
  ``meta_train`` holds the training performers on the meta-training tasks; ``evaluation``
  everything the evaluation needs (evaluation tasks, evaluation subjects), never seen by
  meta-training.
- ``manifest.json``: shard sha256 and counts, normalisation, the split rule, the dropped
  trajectories with their reasons (``Manifest``).

Rows are sorted by (trajectory, k); every file is written atomically with reproducible
bytes, and read without unpickling, its columns and dtypes checked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from exoadapt.errors import InputError
from exoadapt.io import atomic_path

PARTITIONS = ("meta_train", "evaluation")
SPLITS = ("support", "query")
ARMS = ("right", "left")
# Evaluation protocols (DESIGN section 5): who and what the network has not seen.
PROTOCOLS = (
    "meta_train",  # meta-training: training performers on meta-training tasks
    "seen_task_unseen_user",  # an evaluation subject on a meta-training task
    "unseen_task_seen_user",  # a training performer on an evaluation task
    "unseen_task_unseen_user",  # an evaluation subject on an evaluation task
)

TRAJECTORY_COLUMNS: dict[str, str] = {
    "trajectory": "string",  # {source}/{clip}/{arm}
    "task": "string",
    "category": "string",
    "performer": "string",
    "clip": "string",  # {source}/{clip}
    "arm": "string",  # right or left
    "k": "int32",  # sample index in the trajectory, from 0
    "t": "float64",  # s, from the clip's start
    "q": "float64",  # elbow flexion, rad (0 = straight)
    "dq": "float64",  # causal elbow flexion velocity (q_k - q_{k-1}) * rate, rad/s
}
SHARD_COLUMNS: dict[str, str] = {**TRAJECTORY_COLUMNS, "split": "string", "protocol": "string"}
SORT_KEYS = ["trajectory", "k"]


def _typed(frame: pd.DataFrame, columns: dict[str, str]) -> pd.DataFrame:
    return frame[list(columns)].astype(columns).sort_values(SORT_KEYS, ignore_index=True)


def empty_table(columns: dict[str, str]) -> pd.DataFrame:
    """No rows, typed columns: a table (or shard) with nothing in it."""
    return pd.DataFrame({name: pd.Series(dtype=kind) for name, kind in columns.items()})


def write_table(frame: pd.DataFrame, path: str | Path, columns: dict[str, str]) -> None:
    """Write rows with exactly ``columns`` (in order, typed), sorted, atomically. The bytes
    depend on the rows only (no timestamps in Parquet written by pyarrow)."""
    missing = [name for name in columns if name not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    typed = _typed(frame, columns)
    with atomic_path(path) as temporary:
        typed.to_parquet(temporary, index=False, engine="pyarrow", compression="zstd")


def read_table(path: str | Path, columns: dict[str, str]) -> pd.DataFrame:
    """A trajectory table or shard, checked: the columns, no missing values, finite q and
    dq, k counting from 0 in each trajectory, sorted."""
    try:
        frame = pd.read_parquet(path, engine="pyarrow")
    except (OSError, ValueError) as error:
        raise InputError(path, f"not a readable Parquet table: {error}") from None
    missing = [name for name in columns if name not in frame.columns]
    if missing:
        raise InputError(path, f"missing columns {missing}")
    try:
        frame = frame[list(columns)].astype(columns)
    except (TypeError, ValueError) as error:
        raise InputError(path, f"a column has the wrong type: {error}") from None
    if frame.isna().any().any():
        column = str(frame.columns[frame.isna().any()][0])
        raise InputError(path, "missing values", column)
    for column in ("q", "dq", "t"):
        if not np.all(np.isfinite(frame[column].to_numpy())):
            raise InputError(path, "non-finite values", column)
    if "split" in columns and not frame["split"].isin(SPLITS).all():
        raise InputError(path, f"split must be one of {SPLITS}", "split")
    if not frame["arm"].isin(ARMS).all():
        raise InputError(path, f"arm must be one of {ARMS}", "arm")
    sorted_frame = frame.sort_values(SORT_KEYS, ignore_index=True)
    if not sorted_frame.equals(frame.reset_index(drop=True)):
        raise InputError(path, "rows are not sorted by trajectory and k")
    if "split" in columns:
        # A shard keeps a trajectory's own sample numbers; split in time, its query starts
        # after the support and a gap, so k runs on by one within each split only.
        runs = frame.groupby(["trajectory", "split"], sort=False)["k"]
        if (runs.diff().fillna(1) != 1).any() or (runs.transform("min") < 0).any():
            raise InputError(path, "k must count up by one within each trajectory's split", "k")
        return frame
    first = frame.groupby("trajectory", sort=False)["k"].transform("min")
    if (first != 0).any() or (frame.groupby("trajectory")["k"].diff().fillna(1) != 1).any():
        raise InputError(path, "k must count 0, 1, 2, ... in each trajectory", "k")
    return frame


def shard_path(root: str | Path, partition: str, task: str) -> Path:
    if partition not in PARTITIONS:
        raise ValueError(f"partition must be one of {PARTITIONS}, not {partition!r}")
    return Path(root) / "shards" / partition / f"{task}.parquet"
