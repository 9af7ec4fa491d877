"""Meta-training as a Hydra app: ``python -m exoadapt.meta.train [overrides]``; with
``train.objective=pretrain`` (``experiment=pretrain``) the fine-tuning baseline's ordinary
training of the same network, tracked and written the same way.

The config tree is config/train/ (``--help`` lists its groups); the typed schema below is
registered in Hydra's ConfigStore and merged first, so a misspelt key or a wrong type is
an error that names it. Every output path is a config value, so Snakemake can declare them.
A multirun (``sweep=grid`` or ``sweep=optuna``) makes each trial a child of one MLflow
parent run (``exoadapt.tracking.sweep.SweepTracking``).
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from exoadapt.io import atomic_write_json, atomic_write_text
from exoadapt.meta.checkpoint import ModelFile, write_model_file
from exoadapt.meta.device import describe, prepare, training_device, unseen_gpus_warning
from exoadapt.meta.maml import MAML, MAMLConfig
from exoadapt.meta.training import (
    DataSettings,
    TrainSettings,
    checkpoint_path,
    config_hash,
    load_training_data,
    metrics_document,
    start_from_model,
    train,
)
from exoadapt.model.network import NetworkConfig
from exoadapt.paths import CONFIG_DIR
from exoadapt.tracking.sweep import PARENT_FILE

log = logging.getLogger("exoadapt.meta.train")


@dataclass(frozen=True)
class OutputSettings:
    model_path: str = "model.pt"
    metrics_path: str = "metrics.json"
    loss_curve_path: str = "loss_curve.png"
    config_path: str = "config.yaml"  # the resolved config
    checkpoint_dir: str = "results/train/checkpoints"


@dataclass(frozen=True)
class TrackingSettings:
    enabled: bool = True
    store_ready: str = "results/mlflow/store.ready"  # the sentinel of rule mlflow_init
    experiment: str = "meta_training"  # a sweep's trials go to the parent's experiment
    run_name: str = "meta_training"


@dataclass(frozen=True)
class SweepOutput:
    """What a sweep leaves behind (SweepTracking.on_multirun_end)."""

    experiment: str = "sweeps"
    run_name: str = "sweep"
    metric: str = "val_query_loss"  # lower is better
    model_path: str = "results/train/sweeps/best_model.pt"
    summary_path: str = "results/train/sweeps/best.json"


@dataclass(frozen=True)
class AppConfig:
    model: NetworkConfig = field(default_factory=NetworkConfig)
    maml: MAMLConfig = field(default_factory=MAMLConfig)
    data: DataSettings = field(default_factory=DataSettings)
    train: TrainSettings = field(default_factory=TrainSettings)
    output: OutputSettings = field(default_factory=OutputSettings)
    tracking: TrackingSettings = field(default_factory=TrackingSettings)
    sweep_output: SweepOutput = field(default_factory=SweepOutput)


def schema() -> DictConfig:
    """AppConfig as an OmegaConf node for the ConfigStore. The frozen dataclasses make
    read-only nodes, which the config files could not fill in: the flags are cleared (the
    types and the key set still hold; ``typed`` builds the frozen objects)."""
    node = OmegaConf.structured(AppConfig)
    OmegaConf.set_readonly(node, None)
    for section in node.values():
        OmegaConf.set_readonly(section, None)
    return node


ConfigStore.instance().store(name="train_schema", node=schema())


def typed(config: DictConfig) -> AppConfig:
    """The validated config; lists back to the tuples the frozen configs hold."""
    plain = OmegaConf.to_container(config, resolve=True)
    assert isinstance(plain, dict)
    sections = {
        "model": NetworkConfig,
        "maml": MAMLConfig,
        "data": DataSettings,
        "train": TrainSettings,
        "output": OutputSettings,
        "tracking": TrackingSettings,
        "sweep_output": SweepOutput,
    }
    built = {}
    for name, kind in sections.items():
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in plain[name].items()}
        built[name] = kind(**values)
    return AppConfig(**built)


def sweep_parent() -> str | None:
    """The MLflow parent run of this multirun, if SweepTracking made one."""
    hydra_config = HydraConfig.get()
    if hydra_config.mode != RunMode.MULTIRUN:
        return None
    path = Path(hydra_config.sweep.dir) / PARENT_FILE
    return json.loads(path.read_text())["run_id"] if path.is_file() else None


def run_job(config: DictConfig, parent_run_id: str | None = None) -> float:
    """Train one config, write its outputs, track it; the final validation query loss."""
    from exoadapt.tracking.runs import Store, TrackedRun, flatten, plot_loss_curves, provenance_tags

    app = typed(config)
    resolved = OmegaConf.to_container(config, resolve=True)
    assert isinstance(resolved, dict)
    torch.set_num_threads(app.train.threads)
    device = training_device(app.train.device)
    prepare(device)
    log.info("training on %s", describe(device))
    unseen = unseen_gpus_warning(device, os.environ)
    if unseen:
        log.warning(unseen)
    # What is computed depends on the device kind, not on how it was asked for: "auto" on
    # a CPU machine and "cpu" share checkpoints, a CPU and a GPU run do not.
    resolved["train"] = {**resolved["train"], "device": device.type}
    hash_ = config_hash(resolved)
    data = load_training_data(
        app.data,
        app.maml.support_windows,
        app.maml.query_windows,
        app.maml.tasks_per_batch,
        app.train.seed,
        rollout_steps=app.maml.rollout_steps,
    )
    if (app.model.window, app.model.horizon) != (data.spec.window, data.spec.horizon):
        raise ValueError(
            f"model.window/horizon ({app.model.window}, {app.model.horizon}) differ from the "
            f"dataset's ({data.spec.window}, {data.spec.horizon}) in {app.data.dataset_dir}"
        )
    learner = MAML(app.model, app.maml, app.train.seed, velocity=data.velocity, device=device)
    init_sha256 = ""
    if app.train.init_model:
        # The starting weights are part of what is computed: a checkpoint of a run from
        # other weights must not resume this one.
        init_sha256 = start_from_model(learner, app.train.init_model)
        hash_ = config_hash({**resolved, "init_model_sha256": init_sha256})

    run = None
    if app.tracking.enabled:
        store = Store.from_sentinel(app.tracking.store_ready)
        experiment = app.sweep_output.experiment if parent_run_id else app.tracking.experiment
        tags = {
            **provenance_tags(hash_),
            "exoadapt.model_path": app.output.model_path,
            "exoadapt.device": describe(device),
        }
        run = TrackedRun(
            store,
            experiment,
            app.tracking.run_name,
            params=flatten(resolved),
            tags=tags,
            parent_run_id=parent_run_id,
        )
        log.info("MLflow run %s in experiment %s", run.run_id, experiment)
    logged: set[int] = set()

    def on_record(record: Any) -> None:
        if run is not None:
            values = {k: v for k, v in asdict(record).items() if k != "step"}
            run.log_metrics(values, record.step)
        logged.add(record.step)

    try:
        history = train(
            learner,
            data,
            app.train,
            checkpoint=checkpoint_path(app.output.checkpoint_dir, hash_),
            hash_=hash_,
            on_record=on_record,
        )
        for record in history:  # restored from a checkpoint: not yet in this run
            if record.step not in logged:
                on_record(record)
        metadata = {
            "config_hash": hash_,
            "steps": learner.steps_done,
            "seed": app.train.seed,
            "objective": app.train.objective,
            "init_model_sha256": init_sha256,  # "": the seed's random draw
            "device": device.type,  # the arithmetic differs in the last bits between kinds
        }
        write_model_file(app.output.model_path, ModelFile.of(learner, metadata))
        atomic_write_json(
            app.output.metrics_path, metrics_document(history, hash_, data, learner.steps_done)
        )
        atomic_write_text(app.output.config_path, OmegaConf.to_yaml(resolved))
        Path(app.output.loss_curve_path).parent.mkdir(parents=True, exist_ok=True)
        plot_loss_curves(history, app.output.loss_curve_path)
        # The run is complete: its checkpoint would only resume a finished run.
        checkpoint_path(app.output.checkpoint_dir, hash_).unlink(missing_ok=True)
        if run is not None:
            run.log_artifact(app.output.model_path, "model")
            for path in (app.output.metrics_path, app.output.config_path):
                run.log_artifact(path)
            run.log_artifact(app.output.loss_curve_path, "plots")
    except BaseException:
        if run is not None:
            run.finish("FAILED")
        raise
    if run is not None:
        run.finish()
    return history[-1].val_query_loss


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR / "train"), config_name="config")
def main(config: DictConfig) -> float:
    return run_job(config, sweep_parent())


if __name__ == "__main__":
    main()
