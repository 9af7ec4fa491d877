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


def experiment_steps(name: str, directory: Path = EXPERIMENT_DIR) -> int:
    """``train.steps`` of training experiment ``name``."""
    steps = _train_block(name, directory, ()).get("steps")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(
            f"{_experiment_file(name, directory)}: train.steps must be set to a positive "
            f"integer (in the file or the experiments it names), got {steps!r}"
        )
    return steps


def compute_matched_overrides(meta_experiment: str, init_model: str | Path) -> list[str]:
    """The app's overrides (beside ``experiment=`` the pretraining experiment) that make
    the compute-matched baseline: ordinary training continued from ``init_model`` (the
    pretrained network) for as many steps as ``meta_experiment`` meta-trains from it."""
    return [
        "train.objective=pretrain",
        f"train.init_model={init_model}",
        f"train.steps={experiment_steps(meta_experiment)}",
    ]
