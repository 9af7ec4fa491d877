"""Meta-training: the Hydra app, determinism, resuming from a checkpoint, the pretraining
baseline, a sweep tracked as MLflow parent and children, and the MLflow UI serving that
store."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from exoadapt.dataset.contract import SHARD_COLUMNS
from exoadapt.errors import InputError
from exoadapt.meta.checkpoint import read_model_file
from exoadapt.meta.experiments import (
    compute_matched_overrides,
    experiment_steps,
    walltime_matched_overrides,
)
from exoadapt.meta.maml import MAML, adapt
from exoadapt.meta.train import run_job, typed
from exoadapt.meta.training import (
    checkpoint_path,
    config_hash,
    load_training_data,
    start_from_model,
    train,
)
from exoadapt.paths import CONFIG_DIR, REPO_ROOT
from exoadapt.tracking.runs import PARENT_TAG, Store
from exoadapt.tracking.store import StoreLayout, initialise_store, write_store_record

TASKS = ["t0", "t1", "t2", "t3", "t4", "t5"]  # 2 held out, 4 for meta-batches of 3


def trajectory(task: str, number: int, length: int = 80) -> pd.DataFrame:
    """A sinusoid per task (its own frequency) and performer (its own phase)."""
    k = np.arange(length)
    t = k / 100.0
    frequency = 0.5 + 0.25 * TASKS.index(task)
    q = 1.0 + 0.5 * np.sin(2 * np.pi * frequency * t + number)
    dq = np.gradient(q, t)
    performer = f"P{number:02d}"
    support = k < length // 2
    return pd.DataFrame(
        {
            "trajectory": f"synthetic/{performer}-{task}-00/right",
            "task": task,
            "category": "gesture",
            "performer": performer,
            "clip": f"synthetic/{performer}-{task}-00",
            "arm": "right",
            "k": k,
            "t": t,
            "q": q,
            "dq": dq,
            "split": np.where(support, "support", "query"),
            "protocol": "meta_train",
        }
    ).astype(SHARD_COLUMNS)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, write_meta_train_shards) -> Path:
    root = tmp_path_factory.mktemp("dataset")
    shards = {
        task: pd.concat([trajectory(task, n) for n in (1, 2)], ignore_index=True) for task in TASKS
    }
    entries = write_meta_train_shards(root, shards)
    manifest = {
        "window": 20,
        "horizon": 1,
        "normalisation": {"q": {"mean": 1.0, "std": 0.35}, "dq": {"mean": 0.0, "std": 2.0}},
        "seed": 1,
        "rate_hz": 100.0,
        "shards": entries,
        "dropped": [],
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def tiny_config(dataset: Path, out: Path, *overrides: str):
    with initialize_config_dir(str(CONFIG_DIR / "train"), version_base="1.3"):
        return compose(
            "config",
            [
                "experiment=tiny",
                f"data.dataset_dir={dataset}",
                f"output.model_path={out}/model.pt",
                f"output.metrics_path={out}/metrics.json",
                f"output.loss_curve_path={out}/loss_curve.png",
                f"output.config_path={out}/config.yaml",
                f"output.checkpoint_dir={out}/checkpoints",
                "tracking.enabled=false",
                *overrides,
            ],
        )


def test_same_seed_and_config_give_the_same_model_and_metrics(dataset, tmp_path):
    for name in ("a", "b"):
        run_job(tiny_config(dataset, tmp_path / name))
    first, second = (read_model_file(tmp_path / n / "model.pt") for n in ("a", "b"))
    for key, value in first.network_state.items():
        assert torch.equal(value, second.network_state[key]), key
    # Byte for byte: a model file's sha256 keys the runs that start from it.
    model = (tmp_path / "a" / "model.pt").read_bytes()
    assert model == (tmp_path / "b" / "model.pt").read_bytes()
    metrics = (tmp_path / "a" / "metrics.json").read_bytes()
    assert metrics == (tmp_path / "b" / "metrics.json").read_bytes()
    document = json.loads(metrics)
    assert [r["step"] for r in document["history"]] == [2, 4, 6]
    assert np.isfinite(document["final"]["val_query_loss"])
    assert (tmp_path / "a" / "loss_curve.png").stat().st_size > 0
    assert not (tmp_path / "a" / "checkpoints").exists() or not any(
        (tmp_path / "a" / "checkpoints").iterdir()
    )  # a finished run leaves no checkpoint
    # The config hash ignores where outputs go, not what is computed.
    hashes = {
        config_hash(_plain(tiny_config(dataset, tmp_path / d, *o)))
        for d, o in (("x", ()), ("y", ()), ("x", ("maml.inner_lr=0.02",)))
    }
    assert len(hashes) == 2


def _plain(config):
    from omegaconf import OmegaConf

    return OmegaConf.to_container(config, resolve=True)


class Killed(Exception):
    pass


def test_a_killed_run_resumes_to_the_uninterrupted_result(dataset, tmp_path):
    config = tiny_config(dataset, tmp_path, "train.steps=8")
    app, hash_ = typed(config), config_hash(_plain(config))
    data = load_training_data(app.data, 4, 4, 3, app.train.seed)
    checkpoint = checkpoint_path(tmp_path / "checkpoints", hash_)

    whole = MAML(app.model, app.maml, app.train.seed)
    uninterrupted = train(whole, data, app.train)

    def kill_after_five(step: int) -> None:
        if step == 5:  # one step past the checkpoint at 4: that step is lost and redone
            raise Killed

    with pytest.raises(Killed):
        train(
            MAML(app.model, app.maml, app.train.seed),
            data,
            app.train,
            checkpoint=checkpoint,
            hash_=hash_,
            on_step=kill_after_five,
        )
    saved = torch.load(checkpoint, weights_only=True)
    assert saved["learner"]["steps_done"] == 4
    assert isinstance(saved["learner"]["generator"], torch.Tensor)

    fresh = MAML(app.model, app.maml, app.train.seed)  # a new process would start so
    resumed = train(fresh, data, app.train, checkpoint=checkpoint, hash_=hash_)
    assert resumed == uninterrupted
    assert fresh.steps_done == 8
    for (name, value), other in zip(
        whole.network.state_dict().items(), fresh.network.state_dict().values(), strict=True
    ):
        assert torch.equal(value, other), name


def test_a_misspelt_key_is_named(dataset, tmp_path):
    with pytest.raises(ConfigCompositionException) as error:
        tiny_config(dataset, tmp_path, "maml.inner_lrr=0.1")
    assert "inner_lrr" in str(error.value.__cause__ or error.value)
    with pytest.raises(ValueError, match="evaluation partition"):
        typed(tiny_config(dataset, tmp_path, "data.partition=evaluation"))
    with pytest.raises(ValueError, match=r"train\.objective"):
        typed(tiny_config(dataset, tmp_path, "train.objective=reptile"))


# --- The fine-tuning baseline (train.objective=pretrain) -------------------------------
PRETRAIN = "train.objective=pretrain"


def test_pretraining_is_deterministic_and_writes_a_meta_model_shaped_file(dataset, tmp_path):
    for name in ("a", "b"):
        run_job(tiny_config(dataset, tmp_path / name, PRETRAIN))
    run_job(tiny_config(dataset, tmp_path / "meta"))
    first, second, meta = (read_model_file(tmp_path / n / "model.pt") for n in ("a", "b", "meta"))
    assert first.metadata["objective"] == "pretrain" and meta.metadata["objective"] == "meta"
    assert first.network_state.keys() == meta.network_state.keys()
    for key, value in first.network_state.items():
        assert torch.equal(value, second.network_state[key]), key
        assert value.shape == meta.network_state[key].shape, key
        assert not torch.equal(value, meta.network_state[key]), key  # another objective
    metrics = (tmp_path / "a" / "metrics.json").read_bytes()
    assert metrics == (tmp_path / "b" / "metrics.json").read_bytes()
    document = json.loads(metrics)
    assert [r["step"] for r in document["history"]] == [2, 4, 6]
    meta_document = json.loads((tmp_path / "meta" / "metrics.json").read_text())
    assert document["validation_tasks"] == meta_document["validation_tasks"]  # comparable

    # The pretrained weights load into the meta-trained network and adapt like it.
    app = typed(tiny_config(dataset, tmp_path / "c", PRETRAIN))
    learner = MAML(app.model, app.maml, 0)
    learner.network.load_state_dict(first.network_state)
    data = load_training_data(app.data, 4, 4, 3, app.train.seed)
    batch = data.validation[0]
    params = adapt(
        learner.network,
        learner.params(),
        batch.support_x[0],
        batch.support_y[0],
        steps=app.maml.deploy_steps,
        rates=app.maml.inner_lr,
    )
    assert params.keys() == first.network_state.keys()
    assert any(not torch.equal(params[k], first.network_state[k]) for k in params)


def test_meta_training_can_start_from_the_pretrained_weights(dataset, tmp_path):
    run_job(tiny_config(dataset, tmp_path / "pre", PRETRAIN))
    pretrained = tmp_path / "pre" / "model.pt"
    app = typed(tiny_config(dataset, tmp_path / "x"))
    learner = MAML(app.model, app.maml, app.train.seed)
    generator_before = learner.generator.get_state()
    start_from_model(learner, pretrained)
    for name, value in read_model_file(pretrained).network_state.items():
        assert torch.equal(learner.network.state_dict()[name], value), name
    assert torch.equal(learner.generator.get_state(), generator_before)  # same noise after

    for name in ("a", "b"):
        run_job(tiny_config(dataset, tmp_path / name, f"train.init_model={pretrained}"))
    run_job(tiny_config(dataset, tmp_path / "fresh"))
    started, again, fresh = (
        read_model_file(tmp_path / n / "model.pt") for n in ("a", "b", "fresh")
    )
    for key, value in started.network_state.items():
        assert torch.equal(value, again.network_state[key]), key  # deterministic
    assert any(not torch.equal(v, fresh.network_state[k]) for k, v in started.network_state.items())
    assert (
        started.metadata["init_model_sha256"] == hashlib.sha256(pretrained.read_bytes()).hexdigest()
    )
    assert fresh.metadata["init_model_sha256"] == ""
    # The starting weights are in the hash: other weights, another checkpoint.
    hashes = {json.loads((tmp_path / n / "metrics.json").read_text())["config_hash"] for n in "ab"}
    assert len(hashes) == 1
    assert hashes != {json.loads((tmp_path / "fresh" / "metrics.json").read_text())["config_hash"]}

    other = typed(tiny_config(dataset, tmp_path / "y", "model.latent_dim=3"))
    with pytest.raises(InputError, match="network config") as error:
        start_from_model(MAML(other.model, other.maml, 0), pretrained)
    assert str(pretrained) in str(error.value)


def test_the_compute_matched_baseline_trains_on_for_meta_trainings_steps(dataset, tmp_path):
    """Rule pretrain_matched's overrides: ordinary training continued from the pretrained
    weights for exactly as many steps as the meta-training experiment takes; a seed makes
    the same weights twice, another seed others."""
    run_job(tiny_config(dataset, tmp_path / "pre", PRETRAIN))
    pretrained = tmp_path / "pre" / "model.pt"
    meta_steps = experiment_steps("tiny")
    assert meta_steps == typed(tiny_config(dataset, tmp_path / "m")).train.steps
    extra = [*compute_matched_overrides("tiny", pretrained), "train.log_every=1"]
    assert f"train.steps={meta_steps}" in extra and PRETRAIN in extra
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        run_job(tiny_config(dataset, tmp_path / name, *extra, f"train.seed={seed}"))
    first, other = (read_model_file(tmp_path / n / "model.pt") for n in "ac")
    assert first.metadata["steps"] == meta_steps and first.metadata["objective"] == "pretrain"
    assert (
        first.metadata["init_model_sha256"] == hashlib.sha256(pretrained.read_bytes()).hexdigest()
    )
    history = json.loads((tmp_path / "a" / "metrics.json").read_text())["history"]
    assert [record["step"] for record in history] == list(range(1, meta_steps + 1))
    assert (tmp_path / "a" / "model.pt").read_bytes() == (tmp_path / "b" / "model.pt").read_bytes()
    assert any(
        not torch.equal(value, other.network_state[key])
        for key, value in first.network_state.items()
    )
    start = read_model_file(pretrained).network_state
    assert any(not torch.equal(value, start[key]) for key, value in first.network_state.items())
    # The meta-learned network likewise: one seed twice the same bytes, another seed others.
    for name, seed in (("m1", 1), ("m1again", 1), ("m2", 2)):
        run_job(tiny_config(dataset, tmp_path / name, f"train.seed={seed}"))
    model = lambda name: (tmp_path / name / "model.pt").read_bytes()  # noqa: E731
    assert model("m1") == model("m1again") and model("m1") != model("m2")


def test_the_walltime_baseline_trains_the_ratios_steps_validating_as_often(dataset, tmp_path):
    """Rule walltime_pretrain's overrides on a tiny configuration: 2.5 times meta-training's
    6 steps, its 3 validations (every 2 steps) kept at 3 (every 5)."""
    run_job(tiny_config(dataset, tmp_path / "pre", PRETRAIN))
    pretrained = tmp_path / "pre" / "model.pt"
    extra = walltime_matched_overrides("tiny", pretrained, 2.5)
    run_job(tiny_config(dataset, tmp_path / "w", *extra))
    trained = read_model_file(tmp_path / "w" / "model.pt")
    assert trained.metadata["steps"] == 15 and trained.metadata["objective"] == "pretrain"
    history = json.loads((tmp_path / "w" / "metrics.json").read_text())["history"]
    assert [record["step"] for record in history] == [5, 10, 15]
    meta = typed(tiny_config(dataset, tmp_path / "m")).train
    assert len(history) == meta.steps // meta.log_every


def test_every_configured_ablation_trains_on_a_tiny_configuration(dataset, tmp_path):
    """Each entry of meta_ablations.ablations (config.yaml) is overrides the app takes; one
    that changes the network gets its own pretraining with them, as rule
    ablation_meta_train gives it."""
    ablations = yaml.safe_load((CONFIG_DIR / "config.yaml").read_text())["meta_ablations"][
        "ablations"
    ]
    assert {"first_order", "encoder_only", "no_task_encoder", "angle_output"} <= set(ablations)
    run_job(tiny_config(dataset, tmp_path / "pre", PRETRAIN))
    for name, overrides in ablations.items():
        start = tmp_path / "pre" / "model.pt"
        if any(o.startswith("model.") for o in overrides):
            run_job(tiny_config(dataset, tmp_path / f"{name}_pre", PRETRAIN, *overrides))
            start = tmp_path / f"{name}_pre" / "model.pt"
        out = tmp_path / name
        run_job(tiny_config(dataset, out, *overrides, f"train.init_model={start}"))
        trained = read_model_file(out / "model.pt")
        assert trained.metadata["steps"] == experiment_steps("tiny"), name
        final = json.loads((out / "metrics.json").read_text())["final"]
        assert np.isfinite(final["val_query_loss"]), name
        app = typed(tiny_config(dataset, out, *overrides))
        assert (trained.network_config, trained.maml_config) == (app.model, app.maml), name
    no_encoder = read_model_file(tmp_path / "no_task_encoder" / "model.pt").network_state
    assert not any(key.startswith("encoder.") for key in no_encoder)


def test_pretraining_lowers_the_loss_on_a_tiny_dataset(dataset, tmp_path):
    config = tiny_config(
        dataset,
        tmp_path,
        PRETRAIN,
        "train.steps=40",
        "train.log_every=10",
        "train.checkpoint_every=0",
    )
    app = typed(config)
    data = load_training_data(app.data, 4, 4, 3, app.train.seed)
    learner = MAML(app.model, app.maml, app.train.seed)
    history = train(learner, data, app.train)
    assert learner.steps_done == 40
    assert history[-1].train_meta_loss < history[0].train_meta_loss
    assert history[-1].val_query_loss < history[0].val_query_loss


# --- A sweep in a temporary MLflow store ---------------------------------------------------
def fresh_sweep_store(work: Path) -> None:
    """A new MLflow store under ``work/results/mlflow`` with its sentinel, as rule
    mlflow_init leaves it (the sentinel's URI relative to the working directory)."""
    layout = StoreLayout(Path("results/mlflow/mlflow.db"), Path("results/mlflow/artifacts"))
    cwd = Path.cwd()
    os.chdir(work)
    try:
        record = initialise_store(layout, ["meta_training", "sweeps"])
    finally:
        os.chdir(cwd)
    write_store_record(record, work / "results/mlflow/store.ready")


def run_tiny_sweep(work: Path, dataset: Path, *overrides: str, timeout: float = 240) -> None:
    """Two trials of the grid in sweep/grid.yaml on the tiny network, run as a user runs
    them (``python -m exoadapt.meta.train --multirun``) in ``work``, in a fresh store there;
    ``overrides`` e.g. choose the launcher."""
    fresh_sweep_store(work)
    command = [
        sys.executable,
        "-m",
        "exoadapt.meta.train",
        "--multirun",
        "experiment=tiny",
        "sweep=grid",
        "maml.inner_lr=0.005,0.01",
        "maml.outer_lr=0.001",
        f"data.dataset_dir={dataset}",
        *overrides,
    ]
    environment = {**os.environ, "PYTHONPATH": str(REPO_ROOT / "src")}
    done = subprocess.run(
        command, cwd=work, env=environment, capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, (done.stdout + done.stderr)[-4000:]


@pytest.fixture(scope="module")
def swept(dataset, tmp_path_factory) -> Path:
    """A 2-trial grid sweep in a fresh store under a temporary working directory."""
    work = tmp_path_factory.mktemp("sweep")
    run_tiny_sweep(work, dataset)
    return work


def test_a_grid_sweep_is_a_parent_run_with_child_trials(swept):
    store = Store.from_sentinel(swept / "results/mlflow/store.ready")
    cwd = Path.cwd()
    os.chdir(swept)
    try:
        runs = store.client().search_runs([store.experiment_id("sweeps")])
        parent = next(r for r in runs if PARENT_TAG not in r.data.tags)
        kids = [r for r in runs if r.data.tags.get(PARENT_TAG) == parent.info.run_id]
        artifacts = {a.path for a in store.client().list_artifacts(kids[0].info.run_id)}
    finally:
        os.chdir(cwd)
    assert len(runs) == 3 and len(kids) == 2
    assert {k.data.params["maml.inner_lr"] for k in kids} == {"0.005", "0.01"}
    best = min(kids, key=lambda r: r.data.metrics["val_query_loss"])
    assert parent.data.tags["best_run_id"] == best.info.run_id
    assert parent.data.metrics["best_val_query_loss"] == best.data.metrics["val_query_loss"]
    for kid in kids:
        assert kid.info.status == "FINISHED"
        assert kid.data.tags["config_hash"] and kid.data.tags["version.torch"]
        assert "train_query_loss" in kid.data.metrics and "git_commit" in kid.data.tags
    assert {"model", "plots", "metrics.json", "config.yaml"} <= artifacts
    summary = json.loads((swept / "results/train/sweeps/best.json").read_text())
    assert summary["best_run_id"] == best.info.run_id and summary["trials"] == 2
    model = read_model_file(swept / "results/train/sweeps/best_model.pt")
    assert model.maml_config.inner_lr == float(best.data.params["maml.inner_lr"])


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _request(url: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=5) as response:
        return json.loads(response.read() or b"{}")


def test_the_mlflow_ui_lists_the_sweep_runs(swept):
    port = _free_port()
    mlflow = Path(sys.executable).with_name("mlflow")
    server = subprocess.Popen(
        [
            *(str(mlflow), "ui", "--backend-store-uri", "sqlite:///results/mlflow/mlflow.db"),
            *("--host", "127.0.0.1", "--port", str(port), "--workers", "1"),
        ],
        cwd=swept,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: gunicorn/uvicorn workers go too
    )
    base = f"http://127.0.0.1:{port}/api/2.0/mlflow"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                experiments = _request(f"{base}/experiments/search", {"max_results": 10})
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise
                time.sleep(0.5)
        sweeps = next(e for e in experiments["experiments"] if e["name"] == "sweeps")
        runs = _request(f"{base}/runs/search", {"experiment_ids": [sweeps["experiment_id"]]})
        listed = runs["runs"]
        tags = [{t["key"]: t["value"] for t in r["data"].get("tags", [])} for r in listed]
        parents = [
            r["info"]["run_id"] for r, t in zip(listed, tags, strict=True) if PARENT_TAG not in t
        ]
        assert len(parents) == 1
        children = [r for r, t in zip(listed, tags, strict=True) if t.get(PARENT_TAG) == parents[0]]
        assert len(children) == 2
        for child in children:
            names = {m["key"] for m in child["data"]["metrics"]}
            assert {"val_query_loss", "train_query_loss"} <= names
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
