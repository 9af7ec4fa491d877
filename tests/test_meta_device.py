"""Where training runs (train.device): how a name resolves on a machine with and without
GPUs, and that the learner keeps every tensor of its arithmetic on its device.

No GPU is needed. PyTorch's ``meta`` device holds shapes without values, and an operation
mixing a meta tensor with a CPU one fails; so a learner on it finds any tensor made on
the CPU by mistake (a batch, the noise, the multi-step weights, the learned rates), the
way a CUDA run would, in the objective, its gradient, Adam's step and the adaptation."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch
from test_meta_maml import NET, RULE, learner, sine_batch
from test_meta_train import dataset, tiny_config  # noqa: F401 (dataset: a fixture)

from exoadapt.meta.checkpoint import ModelFile, read_model_file
from exoadapt.meta.device import check_device_name, resolve_device, unseen_gpus_warning
from exoadapt.meta.maml import MAML, multi_step_weights
from exoadapt.meta.train import run_job, typed
from exoadapt.meta.training import TrainSettings
from exoadapt.model.rollout import VelocityRule

ELSEWHERE = torch.device("meta")


@pytest.mark.parametrize(
    ("requested", "gpus", "expected"),
    [
        ("auto", 0, "cpu"),
        ("auto", 2, "cuda:0"),
        ("cpu", 2, "cpu"),
        ("cuda", 1, "cuda:0"),
        ("cuda:1", 2, "cuda:1"),
    ],
)
def test_a_device_name_resolves_to_what_the_machine_has(requested, gpus, expected):
    assert resolve_device(requested, gpus) == torch.device(expected)


@pytest.mark.parametrize(("requested", "gpus"), [("cuda", 0), ("cuda:0", 0), ("cuda:2", 2)])
def test_a_named_gpu_that_is_not_there_is_an_error_not_a_cpu_run(requested, gpus):
    with pytest.raises(ValueError, match=rf"train\.device={requested}, but PyTorch sees"):
        resolve_device(requested, gpus)


@pytest.mark.parametrize("name", ["gpu", "CUDA", "cuda:", "mps", ""])
def test_other_device_names_are_refused(name):
    with pytest.raises(ValueError, match=r"train\.device must be auto, cpu, cuda or cuda:N"):
        check_device_name(name)
    with pytest.raises(ValueError, match=r"train\.device"):
        TrainSettings(device=name)


@pytest.mark.parametrize(
    "rule",
    [RULE, replace(RULE, learned_inner_lr=True, multi_step_loss=True, first_order=True)],
    ids=["plain", "learned-rates-multi-step"],
)
def test_the_meta_objective_its_gradient_and_adam_stay_on_the_learners_device(rule):
    maml = MAML(NET, rule, 0, device=ELSEWHERE)
    batch = sine_batch(rule, NET.window, seed=1)  # on the CPU, as the sampler makes it
    assert {p.device for p in maml.meta_parameters()} == {ELSEWHERE}
    loss, parts = maml.meta_loss(batch, maml.draw_noise())
    assert loss.device == ELSEWHERE and parts["query"].device == ELSEWHERE
    gradient = maml.meta_gradient(batch, maml.draw_noise())
    assert {g.device for g in gradient.values()} == {ELSEWHERE}
    loss.backward()
    maml.optimizer.step()
    adapted = maml.adapt(batch.support_x[0], batch.support_y[0])
    assert {p.device for p in adapted.values()} == {ELSEWHERE}


def test_the_rollout_and_pretraining_objectives_stay_on_the_learners_device():
    rule = replace(RULE, rollout_steps=3)
    net = replace(NET, output="residual", residual_scale=0.05)
    maml = MAML(net, rule, 0, velocity=VelocityRule(gain=2.0, offset=0.1), device=ELSEWHERE)
    batch = sine_batch(rule, net.window, seed=2)
    future = {
        name: getattr(batch, f"{name}_y").unsqueeze(-1).expand(-1, -1, 3).contiguous()
        for name in ("support", "query")
    }
    batch = replace(batch, support_future=future["support"], query_future=future["query"])
    loss, _ = maml.meta_loss(batch, maml.draw_noise())
    assert loss.device == ELSEWHERE
    noise = torch.randn(rule.tasks_per_batch, net.latent_dim)
    pooled, errors, kls = maml.pretrain_loss(batch, noise)
    assert {pooled.device, errors.device, kls.device} == {ELSEWHERE}
    support = (batch.support_x[0], batch.support_y[0])
    adapted = maml.adapt(*support, support_future=future["support"][0])
    assert {p.device for p in adapted.values()} == {ELSEWHERE}


def test_multi_step_weights_are_made_on_the_device_asked_for():
    assert multi_step_weights(3, 0, 10, ELSEWHERE).device == ELSEWHERE


def test_the_learners_state_and_its_model_file_are_cpu_copies(tmp_path):
    """What a checkpoint and a model file hold: CPU tensors, and copies, so the learner
    training on does not change a state already taken."""
    maml = learner(replace(RULE, learned_inner_lr=True))
    maml.meta_step(sine_batch(RULE, NET.window, seed=1))
    state, model = maml.state_dict(), ModelFile.of(maml)
    kept = {name: value.clone() for name, value in state["network"].items()}
    maml.meta_step(sine_batch(RULE, NET.window, seed=2))
    for name, value in kept.items():
        assert torch.equal(state["network"][name], value), name
        assert not torch.equal(maml.network.state_dict()[name], value), name
    moments = [t for entry in state["optimizer"]["state"].values() for t in entry.values()]
    tensors = [*state["network"].values(), state["inner_lrs"], *moments]
    tensors += [*model.network_state.values(), model.inner_lrs]
    assert {t.device.type for t in tensors} == {"cpu"}


def test_auto_on_a_machine_without_a_gpu_is_the_cpu_run_bit_for_bit(dataset, tmp_path):  # noqa: F811
    """Same config hash (so the same checkpoints), the same weights and metrics; the model
    file says which kind of device computed it."""
    outputs = {}
    for name in ("auto", "cpu"):
        config = tiny_config(dataset, tmp_path / name, f"train.device={name}")
        run_job(config)
        outputs[name] = typed(config).output
    auto, cpu = (read_model_file(outputs[n].model_path) for n in ("auto", "cpu"))
    assert auto.metadata["device"] == cpu.metadata["device"] == "cpu"
    assert auto.metadata["config_hash"] == cpu.metadata["config_hash"]
    for name, value in auto.network_state.items():
        assert torch.equal(value, cpu.network_state[name]), name
    metrics = [Path(outputs[n].metrics_path).read_text() for n in ("auto", "cpu")]
    assert metrics[0] == metrics[1]
    assert "device: cpu" in Path(outputs["auto"].config_path).read_text()


def test_asking_for_a_gpu_on_this_cpu_build_fails_before_writing_anything(dataset, tmp_path):  # noqa: F811
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    config = tiny_config(dataset, tmp_path / "gpu", "train.device=cuda")
    with pytest.raises(ValueError, match=r"train\.device=cuda, but PyTorch sees no GPU"):
        run_job(config)
    assert not (tmp_path / "gpu").exists()


@pytest.mark.parametrize(
    ("device", "environ", "warned"),
    [
        ("cpu", {"CUDA_VISIBLE_DEVICES": "0"}, True),  # SLURM gave a GPU torch cannot see
        ("cpu", {"CUDA_VISIBLE_DEVICES": "0,1"}, True),
        ("cpu", {}, False),
        ("cpu", {"CUDA_VISIBLE_DEVICES": ""}, False),
        ("cpu", {"CUDA_VISIBLE_DEVICES": "NoDevFiles"}, False),
        ("cuda:0", {"CUDA_VISIBLE_DEVICES": "0"}, False),
    ],
)
def test_a_cpu_run_in_a_job_given_gpus_says_so(device, environ, warned):
    message = unseen_gpus_warning(torch.device(device), environ)
    assert (message is not None) == warned
    if warned:
        assert f"CUDA_VISIBLE_DEVICES={environ['CUDA_VISIBLE_DEVICES']}" in message
