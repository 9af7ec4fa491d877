"""The meta-training loop: meta-batches into ``MAML.meta_step``, a validation score on
held-out tasks, checkpoints to resume from (DESIGN sections 4 and 5).

Validation. A few of the partition's tasks (``validation_tasks``, drawn from the seed) are
held out of the meta-batches; the score is their query loss (MSE + beta KL, z at the
posterior mean; of the rollout when ``maml.rollout_steps`` > 1) after ``deploy_steps``
adaptation steps on their support windows, over a fixed set of meta-batches of those
tasks. The training tasks' query split is already the
meta-objective, so it would not say anything new; the evaluation partition is never read
here (it belongs to the evaluation protocol).

Checkpoints. Every ``checkpoint_every`` meta-steps the learner's whole state (weights,
Adam's moments, the generator's state, the step) and the metrics so far are written
atomically to ``<checkpoint_dir>/<config hash>.pt``; a run with the same config hash and
dataset starts from it. Batch ``i`` depends only on (seed, i) and the learner's noise on
its generator, so a resumed run ends with exactly the weights and metrics of an
uninterrupted one. The file holds plain containers and tensors only and is read with
``torch.load(weights_only=True)``.

Objectives (``train.objective``). ``meta``: MAML's meta-steps. ``pretrain``: the
fine-tuning baseline, ordinary training of the same network on the same batches
(``MAML.pretrain_step``: no inner loop, the network loss on every window of the batch,
support and query pooled, each task's encoder reading its support windows). The budget is
the same: ``train.steps`` optimiser steps of Adam at ``maml.outer_lr``, each on one batch
of ``tasks_per_batch x (support_windows + query_windows)`` windows, the same batches in the
same order (batch ``i`` depends on (seed, i) only). Each pretrain step is cheaper (no
inner loop). Everything else (validation after ``deploy_steps`` adaptation steps on the
same held-out tasks, checkpoints, records) is shared, so the two runs compare directly.

Starting weights (``train.init_model``). A run starts from the seed's random draw, or from
the weights of a model file of the same network, e.g. meta-training from the pretrained
network (MAML then refines an initialisation that already predicts well before any
adaptation). Only the network weights are taken: Adam's moments, learned inner rates and
the generator start as usual, so the run stays a function of (config, seed, that file),
and the file's sha256 joins the config hash that keys checkpoints.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from exoadapt.dataset.sampler import MetaBatch, MetaBatchSampler, read_shards
from exoadapt.dataset.windows import MANIFEST_NAME, Normalisation, WindowSpec
from exoadapt.errors import InputError
from exoadapt.meta.checkpoint import read_model_file, save_document
from exoadapt.meta.device import check_device_name
from exoadapt.meta.maml import MAML, windows_loss_at
from exoadapt.model.rollout import VelocityRule
from exoadapt.motion.clip import sha256_of

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = 1
# Config sections that say where things go, not what is computed: left out of the hash.
UNHASHED_SECTIONS = ("output", "tracking", "sweep_output")
OBJECTIVES = ("meta", "pretrain")  # MAML.meta_step, MAML.pretrain_step


@dataclass(frozen=True)
class TrainSettings:
    seed: int = 20250
    steps: int = 300  # meta-steps
    log_every: int = 10  # a metrics record (and a validation score) every this many steps
    checkpoint_every: int = 50  # 0: never; a multiple of log_every
    threads: int = 1  # torch threads: tiny networks run fastest on one
    objective: str = "meta"  # or "pretrain": the fine-tuning baseline (see the docstring)
    # A model file whose weights start the run instead of the seed's draw ("": none), e.g.
    # meta-training from the pretrained network (see the docstring).
    init_model: str = ""
    # auto: the first GPU PyTorch sees, else the CPU; or cpu, cuda, cuda:N
    # (exoadapt.meta.device). The resolved kind, not this name, joins the config hash.
    device: str = "auto"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"train.objective must be one of {OBJECTIVES}, got {self.objective!r}")
        for name in ("steps", "log_every", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"train.{name} must be at least 1, got {getattr(self, name)}")
        if self.seed < 0:
            raise ValueError(f"train.seed must be non-negative, got {self.seed}")
        check_device_name(self.device)
        if self.checkpoint_every < 0 or self.checkpoint_every % self.log_every:
            # A checkpoint between two records would lose the partial training means.
            raise ValueError(
                f"train.checkpoint_every ({self.checkpoint_every}) must be 0 or a multiple "
                f"of train.log_every ({self.log_every})"
            )


@dataclass(frozen=True)
class DataSettings:
    dataset_dir: str = "results/dataset"
    partition: str = "meta_train"  # never "evaluation" (refused below)
    validation_tasks: int = 4  # held out of the meta-batches, scored after adaptation
    validation_batches: int = 2  # fixed meta-batches of the held-out tasks

    def __post_init__(self) -> None:
        if self.partition == "evaluation":
            raise ValueError("data.partition: the evaluation partition is not for training")
        if self.validation_tasks < 1 or self.validation_batches < 1:
            raise ValueError("data.validation_tasks and data.validation_batches must be >= 1")


@dataclass(frozen=True)
class Record:
    """One point of the loss curves."""

    step: int  # meta-steps done
    train_meta_loss: float  # means over the meta-steps since the last record
    train_query_loss: float
    train_support_loss_before: float
    grad_norm: float
    val_query_loss: float  # held-out tasks after adaptation
    val_query_mse: float


@dataclass(frozen=True)
class TrainingData:
    train: MetaBatchSampler
    validation: tuple[MetaBatch, ...]
    validation_task_ids: tuple[str, ...]
    spec: WindowSpec
    dataset_sha256: str  # of the manifest, which names every shard's sha256
    velocity: VelocityRule  # a rolled sample's dq, for a rollout query loss


def config_hash(resolved: Mapping[str, Any]) -> str:
    """sha256 (16 hex digits) of the resolved config without its output and tracking
    sections: two runs that compute the same thing share it wherever they write."""
    kept = {k: v for k, v in resolved.items() if k not in UNHASHED_SECTIONS}
    text = json.dumps(kept, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def split_validation_tasks(tasks: Sequence[str], count: int, seed: int) -> tuple[str, ...]:
    """``count`` of ``tasks`` to hold out, a function of (sorted tasks, seed) only."""
    ordered = sorted(tasks)
    if count >= len(ordered):
        raise ValueError(f"data.validation_tasks={count} leaves no training task of {len(ordered)}")
    rng = np.random.default_rng([seed, 0x7A1])  # its own stream, not the sampler's
    picked = rng.choice(len(ordered), size=count, replace=False)
    return tuple(sorted(ordered[i] for i in picked))


def load_training_data(
    data: DataSettings,
    support_windows: int,
    query_windows: int,
    tasks_per_batch: int,
    seed: int,
    rollout_steps: int = 1,
) -> TrainingData:
    """The training sampler and the fixed validation batches of one dataset directory;
    query windows with ``rollout_steps`` future angles each (maml.rollout_steps)."""
    manifest_path = Path(data.dataset_dir) / MANIFEST_NAME
    if not manifest_path.is_file():
        raise InputError(manifest_path, "dataset manifest missing; build the dataset first")
    manifest = json.loads(manifest_path.read_text())
    shards = read_shards(data.dataset_dir, manifest, data.partition)
    held_out = split_validation_tasks(list(shards), data.validation_tasks, seed)
    sizes = {
        "support_windows": support_windows,
        "query_windows": query_windows,
        "seed": seed,
        "rollout_steps": rollout_steps,
    }
    train = MetaBatchSampler.from_manifest(
        {t: f for t, f in shards.items() if t not in held_out},
        manifest,
        tasks_per_batch=tasks_per_batch,
        **sizes,
    )
    validation = MetaBatchSampler.from_manifest(
        {t: shards[t] for t in held_out}, manifest, tasks_per_batch=len(held_out), **sizes
    )
    return TrainingData(
        train=train,
        validation=tuple(validation.batch(i) for i in range(data.validation_batches)),
        validation_task_ids=held_out,
        spec=WindowSpec.from_manifest(manifest),
        dataset_sha256=sha256_of(manifest_path),
        velocity=VelocityRule.of(Normalisation.from_manifest(manifest), float(manifest["rate_hz"])),
    )


def validation_loss(learner: MAML, batches: Sequence[MetaBatch]) -> tuple[float, float]:
    """(query loss, query MSE) of the held-out tasks after deployment adaptation, averaged
    over tasks and batches. Deterministic, and draws nothing from the learner's generator
    (so scoring does not change the training run)."""
    totals, mses = [], []
    for batch in batches:
        batch = batch.to(learner.device)
        for task in range(len(batch.task_ids)):
            support_x, support_y = batch.support_x[task], batch.support_y[task]
            support_future, query_future = learner.futures(batch)
            params = learner.adapt(support_x, support_y, support_future=support_future[task])
            with torch.no_grad():
                parts = windows_loss_at(
                    learner.network,
                    params,
                    batch.query_x[task],
                    batch.query_y[task],
                    query_future[task],
                    support_x,
                    support_y,
                    None,
                    learner.rule,
                )
            totals.append(float(parts.total))
            mses.append(float(parts.mse))
    return float(np.mean(totals)), float(np.mean(mses))


def start_from_model(learner: MAML, path: str | Path) -> str:
    """Load the network weights of the model file at ``path`` into ``learner`` (its Adam
    state, inner rates and generator untouched); the file's sha256, for the config hash.
    The file's network config must be the learner's."""
    initial = read_model_file(path)
    if initial.network_config != learner.network.config:
        raise InputError(
            path,
            f"train.init_model: its network config {initial.network_config} is not the "
            f"run's {learner.network.config}",
        )
    with torch.no_grad():
        learner.network.load_state_dict(initial.network_state)
    return sha256_of(Path(path))


# --- Checkpoints ---------------------------------------------------------------------------
def checkpoint_path(checkpoint_dir: str | Path, hash_: str) -> Path:
    return Path(checkpoint_dir) / f"{hash_}.pt"


def save_checkpoint(
    path: Path, learner: MAML, history: Sequence[Record], hash_: str, dataset_sha256: str
) -> None:
    document = {
        "format": CHECKPOINT_FORMAT,
        "config_hash": hash_,
        "dataset_sha256": dataset_sha256,
        "learner": learner.state_dict(),  # the generator's state is a uint8 tensor
        "history": [asdict(record) for record in history],
    }
    save_document(path, document)


def load_checkpoint(
    path: Path, learner: MAML, hash_: str, dataset_sha256: str
) -> list[Record] | None:
    """Restore ``learner`` from ``path`` and return the history so far; None (and the
    learner untouched) when there is no checkpoint of this config and dataset."""
    if not path.is_file():
        return None
    document = torch.load(path, map_location="cpu", weights_only=True)
    if document.get("format") != CHECKPOINT_FORMAT or document.get("config_hash") != hash_:
        log.warning("%s: not a checkpoint of config %s; starting afresh", path, hash_)
        return None
    if document.get("dataset_sha256") != dataset_sha256:
        log.warning("%s: written for another dataset; starting afresh", path)
        return None
    learner.load_state_dict(document["learner"])
    names = {f.name for f in fields(Record)}
    return [Record(**{k: v for k, v in r.items() if k in names}) for r in document["history"]]


# --- The loop ------------------------------------------------------------------------------
def train(
    learner: MAML,
    data: TrainingData,
    settings: TrainSettings,
    *,
    checkpoint: Path | None = None,
    hash_: str = "",
    on_record: Callable[[Record], None] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> list[Record]:
    """Train ``learner`` to ``settings.steps`` steps of ``settings.objective`` (meta-steps
    or pretraining steps), resuming from
    ``checkpoint`` when it holds this config's state; the metrics records, all of them
    (restored ones too). ``on_record`` sees each new record; ``on_step`` each finished
    step (after any checkpoint), e.g. to stop a job."""
    history: list[Record] = []
    if checkpoint is not None:
        restored = load_checkpoint(checkpoint, learner, hash_, data.dataset_sha256)
        if restored is not None:
            history = restored
            log.info("resumed from %s at meta-step %d", checkpoint, learner.steps_done)
    step = learner.meta_step if settings.objective == "meta" else learner.pretrain_step
    pending: list[Any] = []
    for batch in data.train.iterate(learner.steps_done):
        if learner.steps_done >= settings.steps:
            break
        pending.append(step(batch))
        done = learner.steps_done
        if done % settings.log_every == 0 or done == settings.steps:
            record = _record(done, pending, learner, data)
            pending = []
            history.append(record)
            log.info(
                "step %d: train query %.5f, validation query %.5f",
                done,
                record.train_query_loss,
                record.val_query_loss,
            )
            if on_record is not None:
                on_record(record)
        every = settings.checkpoint_every
        if checkpoint is not None and every and done % every == 0 and done < settings.steps:
            save_checkpoint(checkpoint, learner, history, hash_, data.dataset_sha256)
        if on_step is not None:
            on_step(done)
    return history


def _record(step: int, pending: Sequence[Any], learner: MAML, data: TrainingData) -> Record:
    val_loss, val_mse = validation_loss(learner, data.validation)
    return Record(
        step=step,
        train_meta_loss=float(np.mean([m.meta_loss for m in pending])),
        train_query_loss=float(np.mean([m.query_loss for m in pending])),
        train_support_loss_before=float(np.mean([m.support_loss_before for m in pending])),
        grad_norm=float(np.mean([m.grad_norm for m in pending])),
        val_query_loss=val_loss,
        val_query_mse=val_mse,
    )


def metrics_document(
    history: Sequence[Record], hash_: str, data: TrainingData, steps: int
) -> dict[str, Any]:
    """The metrics JSON: no run ids or times, so equal runs write equal files."""
    best = min(history, key=lambda r: r.val_query_loss)
    return {
        "config_hash": hash_,
        "dataset_sha256": data.dataset_sha256,
        "steps": steps,
        "validation_tasks": list(data.validation_task_ids),
        "final": asdict(history[-1]),
        "best_validation": asdict(best),
        "history": [asdict(r) for r in history],
    }
