"""Fixed-size meta-batches for MAML: tasks x support windows x query windows.

Every batch has the same shapes, so a training loop can ``vmap`` its inner loop over the
task axis. Windows and their targets are cut as ``exoadapt.dataset.windows`` says: support
windows only from a task's support rows, query windows only from its query rows.

Sampling, per batch: ``tasks_per_batch`` distinct tasks, uniformly; per task,
``support_windows`` and ``query_windows`` distinct window starts, uniformly over the valid
starts of that split (over all the task's trajectories, so a longer trajectory gives
more windows). Sampling is without replacement throughout: a task whose split has fewer
valid windows than asked is refused when the sampler is built, since repeating windows
would weigh some samples twice in a loss that reads as a mean over distinct windows.

Batch ``i`` depends only on (seed, i), drawn from its own ``numpy`` Generator: the same
seed gives the same batches, and a resumed run continues with ``iterate(start=step)``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields, replace
from itertools import count
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from exoadapt.dataset.contract import PARTITIONS, SHARD_COLUMNS, SORT_KEYS, read_table
from exoadapt.dataset.windows import (
    MANIFEST_NAME,
    Normalisation,
    WindowArrays,
    WindowSpec,
    window_starts,
)
from exoadapt.errors import InputError
from exoadapt.motion.clip import sha256_of


@dataclass(frozen=True)
class MetaBatch:
    """One meta-batch; T tasks, S support and Q query windows each."""

    task_ids: tuple[str, ...]  # (T,)
    support_x: torch.Tensor  # (T, S, window, 2) float32, normalised (q, dq)
    support_y: torch.Tensor  # (T, S) float32, normalised q at k_last + horizon
    query_x: torch.Tensor  # (T, Q, window, 2)
    query_y: torch.Tensor  # (T, Q)
    support_y_rad: torch.Tensor  # (T, S) the support targets in rad
    query_y_rad: torch.Tensor  # (T, Q) the query targets in rad
    # (T, S, R) and (T, Q, R): normalised q at 1 .. R samples after each window, in its
    # own split (a sampler with rollout_steps R; [..., 0] is the one-step target).
    support_future: torch.Tensor | None = None
    query_future: torch.Tensor | None = None

    def to(self, device: torch.device | str) -> MetaBatch:
        tensors = {
            field.name: getattr(self, field.name).to(device)
            for field in fields(self)
            if field.name != "task_ids" and getattr(self, field.name) is not None
        }
        return replace(self, **tensors)


class MetaBatchSampler:
    """An endless, deterministic stream of ``MetaBatch`` from per-task shard frames."""

    def __init__(
        self,
        shards: Mapping[str, pd.DataFrame],
        spec: WindowSpec,
        normalisation: Normalisation,
        *,
        tasks_per_batch: int,
        support_windows: int,
        query_windows: int,
        seed: int,
        rollout_steps: int = 1,
    ) -> None:
        if rollout_steps < 1 or (rollout_steps > 1 and spec.horizon != 1):
            raise ValueError(
                f"rollout_steps must be at least 1 and, above 1, needs one-step windows "
                f"(horizon 1), got {rollout_steps} with horizon {spec.horizon}"
            )
        sizes = {
            "tasks_per_batch": tasks_per_batch,
            "support_windows": support_windows,
            "query_windows": query_windows,
        }
        for name, size in sizes.items():
            if size < 1:
                raise ValueError(f"{name} must be at least 1, got {size}")
        if seed < 0:
            raise ValueError(f"seed must be non-negative, got {seed}")
        self.tasks: tuple[str, ...] = tuple(sorted(shards))
        if len(self.tasks) < tasks_per_batch:
            raise ValueError(
                f"tasks_per_batch={tasks_per_batch} but the shards hold only "
                f"{len(self.tasks)} task(s) ({', '.join(self.tasks) or 'none'}): tasks are "
                "drawn without replacement within a batch, so lower tasks_per_batch"
            )
        self.spec = spec
        self.normalisation = normalisation
        self.tasks_per_batch = tasks_per_batch
        self.support_windows = support_windows
        self.query_windows = query_windows
        self.seed = seed
        self.rollout_steps = rollout_steps
        self._arrays = {
            task: _task_arrays(task, shards[task], spec, normalisation) for task in self.tasks
        }
        if rollout_steps > 1:
            # Windows need their whole future inside their own split.
            reach = WindowSpec(spec.window, rollout_steps)
            self._arrays = {
                task: replace(arrays, starts=window_starts(_sorted(shards[task]), reach))
                for task, arrays in self._arrays.items()
            }
        short = [
            f"{task} ({len(arrays.starts['support'])} support, {len(arrays.starts['query'])} query)"
            for task, arrays in self._arrays.items()
            if len(arrays.starts["support"]) < support_windows
            or len(arrays.starts["query"]) < query_windows
        ]
        if short:
            raise ValueError(
                f"{len(short)} task(s) have fewer valid windows (window={spec.window}, "
                f"horizon={spec.horizon}) than the {support_windows} support and "
                f"{query_windows} query windows asked per task, and windows are not "
                f"repeated: {'; '.join(short)}"
            )

    @classmethod
    def from_manifest(
        cls, shards: Mapping[str, pd.DataFrame], manifest: Mapping[str, Any], **sizes: int
    ) -> MetaBatchSampler:
        """Window, horizon and normalisation from the manifest; ``sizes``: the keyword
        arguments of the constructor (tasks_per_batch, support_windows, query_windows,
        seed)."""
        return cls(
            shards,
            WindowSpec.from_manifest(manifest),
            Normalisation.from_manifest(manifest),
            **sizes,
        )

    @property
    def window_counts(self) -> dict[str, dict[str, int]]:
        """Valid windows per task and split."""
        return {
            task: {split: len(starts) for split, starts in arrays.starts.items()}
            for task, arrays in self._arrays.items()
        }

    def batch(self, index: int) -> MetaBatch:
        """Batch number ``index``: a function of (seed, index) only."""
        if index < 0:
            raise ValueError(f"batch index must be non-negative, got {index}")
        rng = np.random.default_rng([self.seed, index])
        chosen = rng.choice(len(self.tasks), size=self.tasks_per_batch, replace=False)
        parts: dict[str, list[np.ndarray]] = {
            name: [] for name in ("sx", "sy", "sy_rad", "sf", "qx", "qy", "qy_rad", "qf")
        }
        ahead = self.spec.window - 1 + np.arange(1, self.rollout_steps + 1)
        for task_index in chosen:
            arrays = self._arrays[self.tasks[task_index]]
            for split, size, prefix in (
                ("support", self.support_windows, "s"),
                ("query", self.query_windows, "q"),
            ):
                starts = arrays.starts[split]
                picked = starts[rng.choice(len(starts), size=size, replace=False)]
                x, y, y_rad, _ = arrays.cut(picked)
                parts[f"{prefix}x"].append(x)
                parts[f"{prefix}y"].append(y)
                parts[f"{prefix}y_rad"].append(y_rad)
                parts[f"{prefix}f"].append(arrays.target[picked[:, None] + ahead])
        stacked = {name: torch.from_numpy(np.stack(values)) for name, values in parts.items()}
        return MetaBatch(
            task_ids=tuple(self.tasks[i] for i in chosen),
            support_x=stacked["sx"],
            support_y=stacked["sy"],
            query_x=stacked["qx"],
            query_y=stacked["qy"],
            support_y_rad=stacked["sy_rad"],
            query_y_rad=stacked["qy_rad"],
            support_future=stacked["sf"],
            query_future=stacked["qf"],
        )

    def iterate(self, start: int = 0) -> Iterator[MetaBatch]:
        """Batches ``start``, ``start + 1``, ... without end (take what you need)."""
        for index in count(start):
            yield self.batch(index)

    def __iter__(self) -> Iterator[MetaBatch]:
        return self.iterate()


def _sorted(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows in the order ``WindowArrays.of`` cuts them (so positions agree)."""
    return frame.sort_values(SORT_KEYS, ignore_index=True, kind="stable")


def _task_arrays(
    task: str, frame: pd.DataFrame, spec: WindowSpec, normalisation: Normalisation
) -> WindowArrays:
    tasks = frame["task"].unique()
    if len(tasks) != 1 or tasks[0] != task:
        raise ValueError(f"the shard of task {task!r} holds rows of tasks {list(tasks)}")
    return WindowArrays.of(frame, spec, normalisation)


# --- From disk -----------------------------------------------------------------------------
def read_shards(
    dataset_dir: str | Path, manifest: Mapping[str, Any], partition: str
) -> dict[str, pd.DataFrame]:
    """The shards of one partition named in the manifest, by task, each checked against its
    manifest entry (sha256, rows, task) and read with the contract's checks."""
    if partition not in PARTITIONS:
        raise ValueError(f"partition must be one of {PARTITIONS}, not {partition!r}")
    dataset_dir = Path(dataset_dir)
    manifest_path = dataset_dir / MANIFEST_NAME
    entries = manifest.get("shards")
    if not isinstance(entries, list):
        raise InputError(manifest_path, "missing or not a list", "shards")
    shards: dict[str, pd.DataFrame] = {}
    for number, entry in enumerate(entries):
        if not isinstance(entry, Mapping) or any(
            key not in entry for key in ("path", "partition", "task", "sha256")
        ):
            raise InputError(
                manifest_path, "each shard needs path, partition, task, sha256", f"shards[{number}]"
            )
        if entry["partition"] != partition:
            continue
        path = dataset_dir / entry["path"]
        if not path.is_file():
            raise InputError(path, "shard named in the manifest is missing")
        digest = sha256_of(path)
        if digest != entry["sha256"]:
            raise InputError(
                path,
                f"sha256 {digest[:12]}... differs from the manifest's {str(entry['sha256'])[:12]}"
                "...: the shard changed after the manifest was written; rebuild the dataset",
            )
        frame = read_table(path, SHARD_COLUMNS)
        if "rows" in entry and len(frame) != entry["rows"]:
            raise InputError(path, f"{len(frame)} rows, the manifest says {entry['rows']}")
        if not (frame["task"] == entry["task"]).all():
            raise InputError(path, f"rows of another task than {entry['task']!r}", "task")
        if entry["task"] in shards:
            raise InputError(manifest_path, f"two {partition} shards of task {entry['task']!r}")
        shards[str(entry["task"])] = frame
    if not shards:
        raise InputError(manifest_path, f"no shards of partition {partition!r}", "shards")
    return shards


def load_meta_batch_sampler(
    dataset_dir: str | Path,
    manifest: Mapping[str, Any],
    *,
    partition: str = "meta_train",
    tasks_per_batch: int,
    support_windows: int,
    query_windows: int,
    seed: int,
) -> MetaBatchSampler:
    """The sampler over one partition's shards under ``dataset_dir`` (results/dataset)."""
    return MetaBatchSampler.from_manifest(
        read_shards(dataset_dir, manifest, partition),
        manifest,
        tasks_per_batch=tasks_per_batch,
        support_windows=support_windows,
        query_windows=query_windows,
        seed=seed,
    )
