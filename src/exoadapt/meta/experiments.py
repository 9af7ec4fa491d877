"""What the workflow plans from a training experiment's file before anything runs: its
number of steps, read from config/train/experiment/ without composing the app's config.

Composing needs the app's typed schema, whose module imports torch; the Snakefile reads
this at every start, so it follows the experiment files' own rule instead: a file is
``# @package _global_`` YAML whose ``defaults`` list names other experiments (``_self_``
where the file's own values go, last when it is not listed, as in Hydra 1.3). A test
holds it to Hydra's composition for every experiment file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from exoadapt.paths import CONFIG_DIR

EXPERIMENT_DIR = CONFIG_DIR / "train" / "experiment"


def _experiment_file(name: str, directory: Path) -> Path:
    path = directory / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in directory.glob("*.yaml"))
        raise ValueError(f"{path}: no training experiment {name!r} (there are {known})")
    return path


def _train_block(name: str, directory: Path, seen: tuple[str, ...]) -> dict[str, Any]:
    """The ``train`` keys experiment ``name`` sets, its defaults' merged under its own."""
    if name in seen:
        raise ValueError(f"{directory}: experiments include each other: {' -> '.join(seen)}")
    path = _experiment_file(name, directory)
    document = yaml.safe_load(path.read_text()) or {}
    if not isinstance(document, dict):
        raise ValueError(f"{path}: not a mapping")
    defaults = document.get("defaults", [])
    if "_self_" not in defaults:
        defaults = [*defaults, "_self_"]
    merged: dict[str, Any] = {}
    for entry in defaults:
        if entry == "_self_":
            own = document.get("train") or {}
            if not isinstance(own, dict):
                raise ValueError(f"{path}: train is not a mapping")
            merged.update(own)
        elif isinstance(entry, str):
            merged.update(_train_block(entry, directory, (*seen, name)))
        else:
            raise ValueError(f"{path}: a default this reader does not follow: {entry!r}")
    return merged


def _train_integer(name: str, key: str, directory: Path, least: int = 1) -> int:
    value = _train_block(name, directory, ()).get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        kind = "a positive" if least == 1 else f"an integer of at least {least}, an"
        raise ValueError(
            f"{_experiment_file(name, directory)}: train.{key} must be set to {kind} "
            f"integer (in the file or the experiments it names), got {value!r}"
        )
    return value


def experiment_steps(name: str, directory: Path = EXPERIMENT_DIR) -> int:
    """``train.steps`` of training experiment ``name``."""
    return _train_integer(name, "steps", directory)


def experiment_log_every(name: str, directory: Path = EXPERIMENT_DIR) -> int:
    """``train.log_every`` of training experiment ``name``: steps between validations."""
    return _train_integer(name, "log_every", directory)


def compute_matched_overrides(meta_experiment: str, init_model: str | Path) -> list[str]:
    """The app's overrides (beside ``experiment=`` the pretraining experiment) that make
    the compute-matched baseline: ordinary training continued from ``init_model`` (the
    pretrained network) for as many steps as ``meta_experiment`` meta-trains from it."""
    return [
        "train.objective=pretrain",
        f"train.init_model={init_model}",
        f"train.steps={experiment_steps(meta_experiment)}",
    ]


def walltime_matched_overrides(
    meta_experiment: str,
    init_model: str | Path,
    step_cost_ratio: float,
    directory: Path = EXPERIMENT_DIR,
) -> list[str]:
    """The app's overrides (beside ``experiment=`` the pretraining experiment) that make
    the wall-time-matched baseline: ordinary training continued from ``init_model`` for
    the steps that take as long as ``meta_experiment``'s meta-steps, ``step_cost_ratio``
    (a meta-step's time over an ordinary step's, measured by the maml benchmark) times
    as many, rounded. It validates as often in all as meta-training does (``log_every``
    scaled alike), so that the validations, which cost the same in both, add alike, and
    checkpoints every as many validations as meta-training does (0: never)."""
    if not step_cost_ratio > 0:
        raise ValueError(f"the step cost ratio must be positive, got {step_cost_ratio!r}")
    meta_steps = experiment_steps(meta_experiment, directory)
    meta_log_every = experiment_log_every(meta_experiment, directory)
    meta_checkpoint_every = _train_integer(meta_experiment, "checkpoint_every", directory, 0)
    steps = max(1, round(step_cost_ratio * meta_steps))
    log_every = max(1, round(steps * meta_log_every / meta_steps))
    # The app checkpoints only at a validation (a multiple of log_every).
    records_per_checkpoint = round(meta_checkpoint_every / meta_log_every)
    checkpoint_every = log_every * max(1, records_per_checkpoint) if meta_checkpoint_every else 0
    return [
        "train.objective=pretrain",
        f"train.init_model={init_model}",
        f"train.steps={steps}",
        f"train.log_every={log_every}",
        f"train.checkpoint_every={checkpoint_every}",
    ]
