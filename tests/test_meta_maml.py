"""MAML on torch.func: the vmapped meta-gradient against an explicit create_graph loop and
against ``higher`` on identical inputs, the first-order, learned-rate, multi-step and
adapt-z-only options, determinism, resuming, deployment adaptation and the model file."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from exoadapt.dataset.sampler import MetaBatch
from exoadapt.errors import InputError
from exoadapt.meta.checkpoint import ModelFile, read_model_file, write_model_file
from exoadapt.meta.maml import (
    MAML,
    MAMLConfig,
    adapt,
    encode,
    inner_loop,
    loss_at,
    multi_step_weights,
    predict,
    rollout_loss_at,
)
from exoadapt.meta.reference import higher_meta_gradient, loop_meta_gradient
from exoadapt.model.network import NetworkConfig
from exoadapt.model.rollout import VelocityRule

# The paper's form: every weight gets a gradient at once (the default network is tested too).
NET = NetworkConfig(
    window=8, latent_dim=4, conv_channels=3, kernel_size=3, dilations=(1, 3), mlp_hidden=(8,),
    encoder_hidden=(8,), beta=0.1, output="angle",
)  # fmt: skip
# A large inner rate, so that second-order terms are far above float32 rounding.
RULE = MAMLConfig(
    inner_steps=2, inner_lr=0.3, tasks_per_batch=3, support_windows=6, query_windows=5,
    deploy_steps=5,
)  # fmt: skip
TOLERANCE = 1e-5


def sine_batch(config: MAMLConfig, window: int, seed: int) -> MetaBatch:
    """Per task a sine of its own frequency, amplitude and phase, as normalised (q, dq)
    windows and the next angle: a family of related tasks."""
    generator = torch.Generator().manual_seed(seed)
    tasks, count = config.tasks_per_batch, config.support_windows + config.query_windows
    frequency = 0.5 + torch.rand(tasks, 1, 1, generator=generator)
    amplitude = 0.5 + torch.rand(tasks, 1, 1, generator=generator)
    phase = 2 * math.pi * torch.rand(tasks, count, 1, generator=generator)
    t = phase + 0.1 * frequency * torch.arange(window + 1)
    q, dq = amplitude * torch.sin(t), amplitude * torch.cos(t)
    x = torch.stack([q[..., :window], dq[..., :window]], dim=-1)
    y = q[..., window]
    s = config.support_windows
    return MetaBatch(
        task_ids=tuple(f"task{i}" for i in range(tasks)),
        support_x=x[:, :s], support_y=y[:, :s], query_x=x[:, s:], query_y=y[:, s:],
        support_y_rad=y[:, :s], query_y_rad=y[:, s:],
    )  # fmt: skip


def learner(config: MAMLConfig = RULE, net: NetworkConfig = NET, seed: int = 0) -> MAML:
    return MAML(net, config, seed)


def max_difference(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    assert a.keys() == b.keys()
    return max(float((a[k] - b[k]).abs().max()) for k in a)


def test_second_order_meta_gradient_equals_an_explicit_loop_and_higher():
    maml = learner()
    batch, noise = sine_batch(RULE, NET.window, seed=1), maml.draw_noise()
    ours = maml.meta_gradient(batch, noise)
    loop = loop_meta_gradient(maml.network, maml.params(), batch, noise, RULE.inner_lr)
    peer = higher_meta_gradient(maml.network, batch, noise, RULE.inner_lr)
    assert max(float(g.abs().max()) for g in ours.values()) > 1e-2  # not trivially zero
    assert max_difference(ours, loop) < TOLERANCE
    assert max_difference(ours, peer) < TOLERANCE


@pytest.mark.parametrize("output", ["residual", "angle"])
def test_default_network_meta_gradient_equals_higher(output):
    rule = MAMLConfig(tasks_per_batch=2, support_windows=8, query_windows=8)
    net = NetworkConfig(output=output)  # the default network (residual), and the paper's
    maml = learner(rule, net)
    batch, noise = sine_batch(rule, net.window, seed=2), maml.draw_noise()
    ours = maml.meta_gradient(batch, noise)
    peer = higher_meta_gradient(maml.network, batch, noise, rule.inner_lr)
    assert max_difference(ours, peer) < TOLERANCE


def test_first_order_equals_the_first_order_formula_and_differs_from_second_order():
    first = learner(replace(RULE, first_order=True))
    second = learner()
    batch, noise = sine_batch(RULE, NET.window, seed=3), first.draw_noise()
    ours = first.meta_gradient(batch, noise)
    formula = loop_meta_gradient(
        first.network, first.params(), batch, noise, RULE.inner_lr, first_order=True
    )
    assert max_difference(ours, formula) < TOLERANCE
    assert max_difference(ours, second.meta_gradient(batch, noise)) > 1e-3


def test_first_order_gradient_is_the_query_gradient_at_the_adapted_parameters():
    # d theta_K / d theta = I when the inner gradients are constants, so the meta gradient
    # is the mean over tasks of grad L_query(theta_K).
    maml = learner(replace(RULE, first_order=True))
    batch, noise = sine_batch(RULE, NET.window, seed=4), maml.draw_noise()
    expected = {name: torch.zeros_like(p) for name, p in maml.params().items()}
    for task in range(RULE.tasks_per_batch):
        sx, sy = batch.support_x[task], batch.support_y[task]
        current = {k: v.detach() for k, v in maml.params().items()}
        for step in range(RULE.inner_steps):
            current = {k: v.requires_grad_() for k, v in current.items()}
            loss = loss_at(maml.network, current, sx, sy, sx, sy, noise[task, step, 0]).total
            grads = torch.autograd.grad(loss, list(current.values()))
            current = {k: (v - RULE.inner_lr * g).detach() for (k, v), g in
                       zip(current.items(), grads, strict=True)}  # fmt: skip
        current = {k: v.requires_grad_() for k, v in current.items()}
        query = loss_at(
            maml.network, current, batch.query_x[task], batch.query_y[task], sx, sy,
            noise[task, -1, 1],
        ).total  # fmt: skip
        for (name, _), g in zip(current.items(), torch.autograd.grad(query, list(current.values())),
                                strict=True):  # fmt: skip
            expected[name] += g / RULE.tasks_per_batch
    assert max_difference(maml.meta_gradient(batch, noise), expected) < TOLERANCE


def test_learned_inner_rates_get_gradients_that_match_the_loop():
    rule = replace(RULE, learned_inner_lr=True)
    maml = learner(rule)
    with torch.no_grad():  # distinct rates per step and tensor, to check the indexing
        scale = 0.5 + 0.5 * torch.rand(maml.inner_lrs.shape, generator=torch.Generator())
        maml.inner_lrs.mul_(scale)
    assert maml.inner_lrs.shape == (rule.inner_steps, len(maml.names))
    batch, noise = sine_batch(rule, NET.window, seed=5), maml.draw_noise()
    ours = maml.meta_gradient(batch, noise)
    loop = loop_meta_gradient(
        maml.network, maml.params(), batch, noise, maml.inner_lrs,
        extra={"inner_lrs": maml.inner_lrs},
    )  # fmt: skip
    assert float(ours["inner_lrs"].abs().min()) > 0
    assert max_difference(ours, loop) < TOLERANCE
    before = maml.inner_lrs.detach().clone()
    maml.meta_step(batch)
    assert not torch.equal(maml.inner_lrs.detach(), before)  # meta-learned


def test_multi_step_weights_anneal_from_uniform_to_the_last_step():
    torch.testing.assert_close(multi_step_weights(4, 0, 100), torch.full((4,), 0.25))
    middle = multi_step_weights(4, 50, 100)
    torch.testing.assert_close(middle, torch.tensor([0.125, 0.125, 0.125, 0.625]))
    torch.testing.assert_close(multi_step_weights(4, 100, 100), torch.tensor([0.0, 0, 0, 1]))
    torch.testing.assert_close(multi_step_weights(4, 500, 100), torch.tensor([0.0, 0, 0, 1]))


def test_multi_step_loss_changes_the_objective_and_matches_the_loop():
    rule = replace(RULE, multi_step_loss=True, multi_step_anneal=10)
    multi, single = learner(rule), learner()
    batch, noise = sine_batch(rule, NET.window, seed=6), multi.draw_noise()
    multi_loss, parts = multi.meta_loss(batch, noise)
    single_loss, _ = single.meta_loss(batch, noise)
    assert abs(float(multi_loss.detach()) - float(single_loss.detach())) > 1e-4
    # The final query loss is reported the same either way.
    torch.testing.assert_close(parts["query"][:, 0].mean(), single_loss)
    weights = multi_step_weights(rule.inner_steps, 0, rule.multi_step_anneal)
    loop = loop_meta_gradient(
        multi.network, multi.params(), batch, noise, rule.inner_lr, step_weights=weights
    )
    assert max_difference(multi.meta_gradient(batch, noise), loop) < TOLERANCE


def test_adapting_z_only_leaves_the_predictor_fixed_in_the_inner_loop():
    rule = replace(RULE, adapted=("encoder.",))
    maml = learner(rule)
    assert maml.names and all(name.startswith("encoder.") for name in maml.names)
    batch, noise = sine_batch(rule, NET.window, seed=7), maml.draw_noise()
    loop = loop_meta_gradient(
        maml.network, maml.params(), batch, noise, rule.inner_lr, names=maml.names
    )
    ours = maml.meta_gradient(batch, noise)
    assert max_difference(ours, loop) < TOLERANCE
    assert float(ours["predictor.conv_2.weight"].abs().max()) > 0  # still meta-learned
    adapted = maml.adapt(batch.support_x[0], batch.support_y[0])
    for name, value in maml.params().items():
        assert torch.equal(adapted[name], value.detach()) != name.startswith("encoder.")


def run(seed: int, steps: int, rule: MAMLConfig = RULE) -> tuple[MAML, list]:
    maml = learner(rule, seed=seed)
    metrics = [maml.meta_step(sine_batch(rule, NET.window, seed=100 + i)) for i in range(steps)]
    return maml, metrics


def test_same_seed_and_config_give_identical_weights_and_metrics():
    rule = replace(RULE, learned_inner_lr=True, multi_step_loss=True)
    (first, first_metrics), (again, again_metrics) = run(5, 3, rule), run(5, 3, rule)
    assert first_metrics == again_metrics  # exactly, float for float
    for name, value in first.network.state_dict().items():
        assert torch.equal(value, again.network.state_dict()[name]), name
    assert torch.equal(first.inner_lrs, again.inner_lrs)
    _, other_metrics = run(6, 3, rule)
    assert other_metrics != first_metrics
    assert all(math.isfinite(m.meta_loss) for m in first_metrics)


def test_resuming_from_a_state_dict_continues_bit_for_bit(tmp_path):
    whole, whole_metrics = run(8, 4)
    half, half_metrics = run(8, 2)
    path = tmp_path / "state.pt"
    torch.save(half.state_dict(), path)
    resumed = learner(seed=999)  # every bit of state comes from the file
    resumed.load_state_dict(torch.load(path, weights_only=True))
    rest = [resumed.meta_step(sine_batch(RULE, NET.window, seed=100 + i)) for i in (2, 3)]
    assert half_metrics + rest == whole_metrics
    for name, value in whole.network.state_dict().items():
        assert torch.equal(value, resumed.network.state_dict()[name])


def test_meta_training_lowers_the_query_loss():
    _, metrics = run(0, 25, replace(RULE, inner_lr=0.05, outer_lr=1e-2))
    first = sum(m.query_loss for m in metrics[:5]) / 5
    last = sum(m.query_loss for m in metrics[-5:]) / 5
    assert last < 0.7 * first


def test_five_deployment_steps_on_a_sine_demonstration_lower_its_loss():
    maml = learner(replace(RULE, inner_lr=0.05))
    demo = sine_batch(replace(RULE, tasks_per_batch=1, support_windows=40), NET.window, seed=9)
    sx, sy = demo.support_x[0], demo.support_y[0]
    params = maml.params()
    adapted = maml.adapt(sx, sy)
    assert adapted.keys() == params.keys()
    assert not any(value.requires_grad for value in adapted.values())  # no graph kept

    def loss(values):
        return float(loss_at(maml.network, values, sx, sy, sx, sy, None).total.detach())

    assert loss(adapted) < 0.9 * loss(params)
    mean, _ = encode(maml.network, adapted, sx, sy)
    torch.testing.assert_close(
        predict(maml.network, adapted, sx, mean),
        torch.func.functional_call(maml.network, adapted, (sx, sx, sy)).prediction,
    )
    unchanged = adapt(maml.network, params, sx, sy, steps=0)
    for name, value in params.items():
        assert torch.equal(unchanged[name], value.detach())


def test_a_batch_of_other_shapes_is_refused():
    maml = learner()
    batch = sine_batch(replace(RULE, support_windows=7), NET.window, seed=10)
    with pytest.raises(ValueError, match="support_x"):
        maml.meta_step(batch)


def test_model_file_round_trip_with_weights_only(tmp_path):
    maml, _ = run(3, 1, replace(RULE, learned_inner_lr=True))
    path = tmp_path / "model.pt"
    write_model_file(path, ModelFile.of(maml, {"git_commit": "abc123", "meta_steps": 1}))
    model = read_model_file(path)
    assert model.network_config == NET and model.maml_config == maml.config
    assert model.metadata == {"git_commit": "abc123", "meta_steps": 1}
    assert torch.equal(model.inner_lrs, maml.inner_lrs.detach())
    restored = model.network()
    for name, value in maml.network.state_dict().items():
        assert torch.equal(restored.state_dict()[name], value)


class Payload:
    """Any object that only unpickling could rebuild."""


def test_model_file_refuses_pickled_objects_and_wrong_weights(tmp_path):
    pickled = tmp_path / "pickled.pt"
    torch.save({"format_version": 1, "payload": Payload()}, pickled)
    with pytest.raises(InputError, match="not a readable model file"):
        read_model_file(pickled)
    maml = learner()
    model = ModelFile.of(maml)
    other = replace(model, network_config=replace(NET, conv_channels=4))
    write_model_file(tmp_path / "other.pt", other)
    with pytest.raises(InputError, match="weights do not fit"):
        read_model_file(tmp_path / "other.pt")


@pytest.mark.parametrize("output", ["residual", "angle"])
def test_the_pretraining_objective_is_the_network_loss_on_the_pooled_windows(output):
    net = replace(NET, output=output, residual_scale=0.05)
    maml = learner(net=net)
    batch = sine_batch(RULE, net.window, seed=4)
    state = maml.generator.get_state()
    noise = torch.randn(RULE.tasks_per_batch, net.latent_dim, generator=maml.generator)
    maml.generator.set_state(state)
    expected = 0.0
    with torch.no_grad():
        for task in range(RULE.tasks_per_batch):
            sx, sy = batch.support_x[task], batch.support_y[task]
            x = torch.cat([sx, batch.query_x[task]])
            y = torch.cat([sy, batch.query_y[task]])
            parts = loss_at(maml.network, maml.params(), x, y, sx, sy, noise[task])
            expected += float(parts.total) / RULE.tasks_per_batch
    metrics = maml.pretrain_step(batch)
    assert metrics.meta_loss == pytest.approx(expected, rel=1e-5)


def rollout_batch(rule: MAMLConfig, window: int, steps: int, seed: int):
    """sine_batch with each window's next ``steps`` angles (a random walk from its target)."""
    batch = sine_batch(rule, window, seed)
    generator = torch.Generator().manual_seed(seed + 100)

    def future(y: torch.Tensor) -> torch.Tensor:
        walk = 0.01 * torch.randn(*y.shape, steps, generator=generator).cumsum(-1)
        return y.unsqueeze(-1) + walk - walk[..., :1]

    return replace(
        batch, support_future=future(batch.support_y), query_future=future(batch.query_y)
    )


def test_a_rollout_loss_is_each_tasks_rollout_loss_after_a_rollout_inner_loop():
    velocity = VelocityRule(gain=2.0, offset=0.1)
    config = replace(RULE, rollout_steps=4, inner_lr=0.01)  # RULE's 0.3 diverges here
    net = replace(NET, output="residual", residual_scale=0.05)
    maml = MAML(net, config, 0, velocity=velocity)
    batch, noise = rollout_batch(config, net.window, 4, seed=3), maml.draw_noise()
    _, parts = maml.meta_loss(batch, noise)
    for task in range(config.tasks_per_batch):
        sx, sy = batch.support_x[task], batch.support_y[task]
        params, losses = maml.params(), []
        for step in range(config.inner_steps):  # the inner loop written out
            loss = rollout_loss_at(
                maml.network, params, sx, batch.support_future[task], sx, sy,
                noise[task, step, 0], velocity,
            ).total  # fmt: skip
            grads = torch.autograd.grad(loss, list(params.values()), create_graph=True)
            params = {
                name: value - config.inner_lr * g
                for (name, value), g in zip(params.items(), grads, strict=True)
            }
            losses.append(loss)
        expected = rollout_loss_at(
            maml.network, params, batch.query_x[task], batch.query_future[task], sx, sy,
            noise[task, -1, 1], velocity,
        )  # fmt: skip
        torch.testing.assert_close(parts["query"][task, 0], expected.total)
        torch.testing.assert_close(parts["support"][task], torch.stack(losses).detach())
    # A rollout of one step is the paper's one-step loss.
    one = MAML(net, replace(config, rollout_steps=1), 0)
    loss_one, _ = one.meta_loss(replace(batch, support_future=None, query_future=None), noise)
    first = MAML(net, replace(config, rollout_steps=1), 0, velocity=velocity)
    loss_first, _ = first.meta_loss(batch, noise)
    torch.testing.assert_close(loss_one, loss_first)
    gradient = maml.meta_gradient(batch, noise)
    assert all(torch.isfinite(g).all() for g in gradient.values())
    # Deployment adapts on the demonstration's rollouts the same way.
    adapted = maml.adapt(batch.support_x[0], batch.support_y[0], 2, batch.support_future[0])
    plain = adapt(maml.network, maml.params(), batch.support_x[0], batch.support_y[0], steps=2)
    with pytest.raises(ValueError, match="future angles"):
        maml.adapt(batch.support_x[0], batch.support_y[0], 2)
    assert any(not torch.equal(adapted[k], plain[k]) for k in adapted)


def test_a_rollout_loss_needs_the_velocity_rule_and_the_future():
    config = replace(RULE, rollout_steps=3)
    with pytest.raises(ValueError, match="velocity rule"):
        MAML(NET, config, 0)
    maml = MAML(NET, config, 0, velocity=VelocityRule(1.0, 0.0))
    with pytest.raises(ValueError, match="support_future"):
        maml.meta_loss(sine_batch(config, NET.window, 1), maml.draw_noise())
    with pytest.raises(ValueError, match="support_future"):
        maml.pretrain_step(sine_batch(config, NET.window, 1))


def test_an_inner_gradient_bound_rescales_each_step_to_that_norm():
    maml = learner()
    batch = sine_batch(RULE, NET.window, seed=6)
    sx, sy = batch.support_x[0], batch.support_y[0]
    params = {k: v.detach() for k, v in maml.params().items()}
    (bounded,), _ = inner_loop(
        maml.network, params, maml.names, 0.1, sx, sy, None, 1, max_grad_norm=1e-3
    )
    (free,), _ = inner_loop(maml.network, params, maml.names, 0.1, sx, sy, None, 1)
    step_free = torch.sqrt(sum((free[k] - params[k]).square().sum() for k in params))
    step_bounded = torch.sqrt(sum((bounded[k] - params[k]).square().sum() for k in params))
    assert float(step_free) > 0.1 * 1e-3  # the bound binds
    assert float(step_bounded) == pytest.approx(0.1 * 1e-3, rel=1e-4)
    for k in params:  # the same direction
        torch.testing.assert_close(
            bounded[k] - params[k], (free[k] - params[k]) * step_bounded / step_free
        )
    with pytest.raises(ValueError, match="inner_max_grad_norm"):
        MAMLConfig(inner_max_grad_norm=0.0)
