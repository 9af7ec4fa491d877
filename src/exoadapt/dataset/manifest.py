"""results/dataset/manifest.json: what the dataset holds and how it was cut (``Manifest``).

The shards' sha256 and counts (per split and arm, per protocol), the normalisation (from the
meta-training rows only), the drop and split rules with their parameters, and every dropped
trajectory with its reason. Paths are relative to results/dataset; keys and lists are
sorted and nothing depends on the time or the machine, so the same inputs give the same
bytes. Written atomically; read back checked.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from exoadapt.dataset.contract import ARMS, PARTITIONS, PROTOCOLS, SPLITS
from exoadapt.dataset.settings import DatasetSettings
from exoadapt.dataset.splits import SPLIT_RULES
from exoadapt.dataset.trajectories import DROP_REASONS, Dropped
from exoadapt.errors import InputError
from exoadapt.io import atomic_write_text

FORMAT_VERSION = 2  # 2: dq is the causal backward difference (1: centred)
MANIFEST_NAME = "manifest.json"
TRAJECTORIES_NAME = "trajectories.parquet"

DROP_RULE_TEXT = {
    "no_task_label": "the clip has no task label, or one not in the task catalogue",
    "nan": "some q is not finite (unsolved retargeting frames); never trimmed",
    "too_short": "fewer than min_samples samples",
    "implausible_velocity": "some |dq| (backward difference of q) above max_velocity_rad_s",
}
SPLIT_RULE_TEXT = {
    "summary": (
        "meta_train: training performers on meta-training tasks; evaluation: evaluation "
        "subjects on any task and anyone on an evaluation task. Per shard, support and query "
        "are disjoint by performer where the task has two or more performers, else by clip "
        "where the performer has two or more clips, else in time within the clip with a gap "
        "of gap_samples left out between them."
    ),
    "performer": (
        "a seeded permutation (seed, task id) puts support_performer_share of the task's "
        "performers (at least one, at most all but one) in the support, the rest in the "
        "query, each with all their clips and both arms"
    ),
    "clip": "the performer's first clip (take 00) is the support, the later clips the query",
    "time": (
        "the first support_fraction of the samples are the support, the next gap_samples "
        "(window + horizon) are left out, the rest is the query"
    ),
}


@dataclass(frozen=True)
class Counts:
    trajectories: int
    samples: int

    @classmethod
    def of(cls, frame: pd.DataFrame) -> Counts:
        return cls(int(frame["trajectory"].nunique()), len(frame))


@dataclass(frozen=True)
class Moments:
    mean: float
    std: float  # population standard deviation

    @classmethod
    def of(cls, values: np.ndarray) -> Moments:
        return cls(float(np.mean(values)), float(np.std(values)))


@dataclass(frozen=True)
class Normalisation:
    """Mean and spread of q (rad) and dq (rad/s) for the network's inputs."""

    computed_from: str  # the partition whose rows gave them: always meta_train
    rows: int
    q: Moments
    dq: Moments

    @classmethod
    def of_rows(cls, frame: pd.DataFrame, partition: str = "meta_train") -> Normalisation:
        if frame.empty:
            raise ValueError(
                "no meta-training rows: the normalisation (and meta-training) needs at "
                "least one training performer on a meta-training task"
            )
        return cls(
            partition,
            len(frame),
            Moments.of(frame["q"].to_numpy(dtype=float)),
            Moments.of(frame["dq"].to_numpy(dtype=float)),
        )


@dataclass(frozen=True)
class TableEntry:
    path: str  # relative to results/dataset
    sha256: str
    rows: int
    trajectories: int


@dataclass(frozen=True)
class ShardEntry:
    path: str  # relative to results/dataset
    partition: str
    task: str
    category: str
    sha256: str
    rows: int
    trajectories: int
    gap_samples_left_out: int
    rules: dict[str, int]  # split rule -> trajectories
    # split -> arm -> counts; a trajectory split in time counts in both splits
    splits: dict[str, dict[str, Counts]]
    protocols: dict[str, Counts]
    performers: dict[str, list[str]]  # split -> performers


@dataclass(frozen=True)
class Manifest:
    format_version: int
    seed: int
    rate_hz: float
    window: int
    horizon: int
    drop_rules: dict[str, Any]
    split: dict[str, Any]  # the split rule: its text and parameters
    normalisation: Normalisation
    trajectories: TableEntry
    shards: tuple[ShardEntry, ...]
    totals: dict[str, Any]
    dropped: tuple[Dropped, ...]
    dropped_counts: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def shard(self, partition: str, task: str) -> ShardEntry:
        for entry in self.shards:
            if (entry.partition, entry.task) == (partition, task):
                return entry
        raise KeyError(f"no {partition} shard for task {task!r}")


def drop_rules(settings: DatasetSettings) -> dict[str, Any]:
    return {
        "min_samples": settings.min_samples,
        "max_velocity_rad_s": settings.max_velocity_rad_s,
        "reasons": dict(DROP_RULE_TEXT),
    }


def split_rule(settings: DatasetSettings) -> dict[str, Any]:
    return {
        **SPLIT_RULE_TEXT,
        "support_fraction": settings.support_fraction,
        "support_performer_share": settings.support_performer_share,
        "gap_samples": settings.gap_samples,
        "example_samples": settings.example_samples,
    }


def _sorted_counts(groups: Mapping[str, pd.DataFrame]) -> dict[str, Counts]:
    return {str(key): Counts.of(rows) for key, rows in sorted(groups.items())}


def split_counts(rows: pd.DataFrame) -> dict[str, dict[str, Counts]]:
    return {
        split: {
            arm: Counts.of(rows[(rows["split"] == split) & (rows["arm"] == arm)]) for arm in ARMS
        }
        for split in SPLITS
    }


def protocol_counts(rows: pd.DataFrame) -> dict[str, Counts]:
    return _sorted_counts(
        {str(p): group for p, group in rows.groupby("protocol", sort=True, observed=True)}
    )


def shard_entry(
    path: str,
    partition: str,
    task: str,
    category: str,
    sha256: str,
    rows: pd.DataFrame,
    rules: Mapping[str, int],
    gap_samples_left_out: int,
) -> ShardEntry:
    return ShardEntry(
        path=path,
        partition=partition,
        task=task,
        category=category,
        sha256=sha256,
        rows=len(rows),
        trajectories=int(rows["trajectory"].nunique()),
        gap_samples_left_out=int(gap_samples_left_out),
        rules={rule: int(rules.get(rule, 0)) for rule in SPLIT_RULES},
        splits=split_counts(rows),
        protocols=protocol_counts(rows),
        performers={
            split: sorted(rows.loc[rows["split"] == split, "performer"].astype(str).unique())
            for split in SPLITS
        },
    )


def totals(rows: pd.DataFrame, shards: tuple[ShardEntry, ...], dropped: int) -> dict[str, Any]:
    """Counts over all shards, as plain JSON values (they read back as they were written):
    per partition, split and protocol; and the dropped."""
    per_partition = {}
    for partition in PARTITIONS:
        own = rows[rows["partition"] == partition]
        per_partition[partition] = {
            "shards": sum(entry.partition == partition for entry in shards),
            "rows": len(own),
            "trajectories": int(own["trajectory"].nunique()),
            "splits": {split: asdict(Counts.of(own[own["split"] == split])) for split in SPLITS},
            "protocols": {p: asdict(c) for p, c in protocol_counts(own).items()},
        }
    return {
        "kept_trajectories": int(rows["trajectory"].nunique()),
        "dropped_trajectories": dropped,
        "partitions": per_partition,
    }


def dropped_counts(dropped: tuple[Dropped, ...]) -> dict[str, int]:
    return {reason: sum(d.reason == reason for d in dropped) for reason in DROP_REASONS}


def manifest_text(manifest: Manifest) -> str:
    return json.dumps(manifest.to_dict(), indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_manifest(manifest: Manifest, path: str | Path) -> None:
    atomic_write_text(path, manifest_text(manifest))


def _counts(raw: Mapping[str, Any]) -> Counts:
    return Counts(int(raw["trajectories"]), int(raw["samples"]))


def _normalisation(raw: Mapping[str, Any]) -> Normalisation:
    return Normalisation(
        raw["computed_from"], int(raw["rows"]), Moments(**raw["q"]), Moments(**raw["dq"])
    )


def _shard(raw: Mapping[str, Any]) -> ShardEntry:
    return ShardEntry(
        **{
            **raw,
            "splits": {
                split: {arm: _counts(c) for arm, c in arms.items()}
                for split, arms in raw["splits"].items()
            },
            "protocols": {p: _counts(c) for p, c in raw["protocols"].items()},
        }
    )


def manifest_from_dict(document: Mapping[str, Any]) -> Manifest:
    return Manifest(
        **{
            **document,
            "normalisation": _normalisation(document["normalisation"]),
            "trajectories": TableEntry(**document["trajectories"]),
            "shards": tuple(_shard(raw) for raw in document["shards"]),
            "dropped": tuple(Dropped(**raw) for raw in document["dropped"]),
        }
    )


def read_manifest(path: str | Path) -> Manifest:
    """The manifest, checked: its version, its fields, known partitions, protocols, reasons."""
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except ValueError as error:
        raise InputError(path, f"not JSON: {error}") from None
    if not isinstance(document, dict) or document.get("format_version") != FORMAT_VERSION:
        version = document.get("format_version") if isinstance(document, dict) else None
        raise InputError(path, f"format version {version!r}, expected {FORMAT_VERSION}")
    try:
        manifest = manifest_from_dict(document)
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"does not match the manifest contract: {error!r}") from None
    for entry in manifest.shards:
        if entry.partition not in PARTITIONS or not set(entry.protocols) <= set(PROTOCOLS):
            raise InputError(path, "unknown partition or protocol", f"shards[{entry.path}]")
    if any(d.reason not in DROP_REASONS for d in manifest.dropped):
        raise InputError(path, f"a drop reason is not one of {DROP_REASONS}", "dropped")
    return manifest
