"""Forecasts of the elbow angle 1 .. H samples ahead, by the network and by the simple
baselines, batched over trajectories (DESIGN section 5, "Evaluation protocol").

The network predicts one step; longer horizons are autoregressive
(``exoadapt.model.rollout``, the same rollout as the multi-step training loss): the
predicted angle becomes the window's newest sample and its velocity is the backward
difference ``(q_next - q_last) * rate``, the dataset's own definition of dq (causal), so
a rolled window is built exactly like a recorded one. z is the posterior mean given the
demonstration, computed once per trajectory with the (adapted) encoder; the query never
reaches the encoder.

Adaptation (``adaptation_path``) is the deployment rule of ``exoadapt.meta.maml.adapt``:
plain gradient steps on the demonstration's windows, z at the posterior mean, the model's
inner rates; the parameters after every step 0 .. K are returned so that one pass scores
the whole curve. It is ``inner_loop`` itself, vmapped over trajectories.

Training from scratch (``scratch_parameters``): the same network, freshly initialised
from the seed, trained on the demonstration alone with Adam (full batch), each
trajectory its own network; vmapped the same way, Adam written out as a pure update. It
trains on the one-step loss even where the meta model's is a rollout's: 300 Adam steps on
10-step rollouts would cost ten times as much (about half an hour for the default set).

Baselines without parameters: zero-order hold (``q_{t+h} = q_t``) and constant velocity
(``q_{t+h} = q_t + h dq_t / rate``, with the window's last, causal, dq).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.func import grad, vmap

from exoadapt.dataset.windows import Normalisation
from exoadapt.meta.checkpoint import ModelFile
from exoadapt.meta.maml import (
    Params,
    adapted_names,
    encode,
    inner_loop,
    loss_at,
    predict,
)
from exoadapt.model.network import TaskNetwork
from exoadapt.model.rollout import Step, VelocityRule
from exoadapt.model.rollout import rollout as normalised_rollout


@dataclass(frozen=True)
class NetworkModel:
    """A trained network ready to adapt: its parameters and the inner-loop rule."""

    network: TaskNetwork
    params: Params
    names: tuple[str, ...]  # adapted parameter names
    rates: float | torch.Tensor  # alpha, or (K, len(names)) learned rates
    rollout_steps: int  # the loss it was trained (and adapts) on: 1 = one step
    rule: VelocityRule | None  # the data's velocity rule for a rollout loss, else None
    max_grad_norm: float | None  # its inner loop's gradient bound

    @classmethod
    def of(cls, model: ModelFile, velocity: VelocityRule) -> NetworkModel:
        network = model.network()
        params = {name: value.detach() for name, value in network.named_parameters()}
        maml = model.maml_config
        rates = model.inner_lrs if model.inner_lrs is not None else maml.inner_lr
        names = adapted_names(network, maml.adapted)
        rule = velocity if maml.rollout_steps > 1 else None
        return cls(
            network, params, names, rates, maml.rollout_steps, rule, maml.inner_max_grad_norm
        )

    def demo_futures(self, support_future: torch.Tensor) -> torch.Tensor:
        """The demonstration targets its loss reads: (M, S, rollout_steps)."""
        if support_future.shape[-1] < self.rollout_steps:
            raise ValueError(
                f"the model adapts on {self.rollout_steps}-step rollouts; the demonstration "
                f"windows hold {support_future.shape[-1]} future angles"
            )
        return support_future[..., : self.rollout_steps]


def rollout(
    step: Step, x: torch.Tensor, steps: int, normalisation: Normalisation, rate_hz: float
) -> torch.Tensor:
    """(..., steps) angles in rad, 1 .. steps samples after the windows x (..., window, 2)."""
    rule = VelocityRule.of(normalisation, rate_hz)
    return normalisation.angle_rad(normalised_rollout(step, x, steps, rule))


def zero_order_hold(x: torch.Tensor, steps: int, normalisation: Normalisation) -> torch.Tensor:
    last = normalisation.angle_rad(x[..., -1, 0])
    return last.unsqueeze(-1).expand(*last.shape, steps)


def constant_velocity(
    x: torch.Tensor, steps: int, normalisation: Normalisation, rate_hz: float
) -> torch.Tensor:
    last = normalisation.angle_rad(x[..., -1, 0])
    velocity = x[..., -1, 1] * normalisation.dq_std + normalisation.dq_mean
    ahead = torch.arange(1, steps + 1, dtype=x.dtype) / rate_hz
    return last.unsqueeze(-1) + velocity.unsqueeze(-1) * ahead


def batched(params: Params, trajectories: int) -> Params:
    """One copy of ``params`` per trajectory, (M, ...) each."""
    return {
        name: value.expand(trajectories, *value.shape).clone() for name, value in params.items()
    }


def adaptation_path(
    model: NetworkModel,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    steps: int,
    support_future: torch.Tensor | None = None,
) -> list[Params]:
    """Per-trajectory parameters after 0 .. ``steps`` adaptation steps on the
    demonstrations (support_x (M, S, window, 2), support_y (M, S), and support_future
    (M, S, R) for a model adapted on rollouts); each (M, ...)."""
    trajectories = support_x.shape[0]
    path = [batched(model.params, trajectories)]
    if steps == 0:
        return path

    if support_future is None:
        support_future = support_y.unsqueeze(-1)
    futures = model.demo_futures(support_future)

    def one(sx: torch.Tensor, sy: torch.Tensor, sf: torch.Tensor) -> list[Params]:
        adapted, _ = inner_loop(
            model.network, model.params, model.names, model.rates, sx, sy, None, steps,
            support_future=sf, rule=model.rule, max_grad_norm=model.max_grad_norm,
        )  # fmt: skip
        return adapted

    with torch.no_grad():  # torch.func.grad still differentiates; no graph to the weights
        adapted = vmap(one, randomness="error")(support_x, support_y, futures)
    path.extend({name: value.detach() for name, value in p.items()} for p in adapted)
    return path


def network_forecast(
    network: TaskNetwork,
    params: Params,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    query_x: torch.Tensor,
    steps: int,
    normalisation: Normalisation,
    rate_hz: float,
) -> torch.Tensor:
    """(M, Q, steps) rad: each trajectory's network (params (M, ...)) rolled out from its
    query windows (M, Q, window, 2), z from its demonstration."""
    with torch.no_grad():
        mean, _ = vmap(lambda p, sx, sy: encode(network, p, sx, sy))(params, support_x, support_y)
        step_all = vmap(lambda p, x, z: predict(network, p, x, z))
        return rollout(
            lambda window: step_all(params, window, mean), query_x, steps, normalisation, rate_hz
        )


def scratch_parameters(
    network: TaskNetwork,
    initial: Params,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    steps: int,
    lr: float,
    betas: tuple[float, float] = (0.9, 0.999),
    eps: float = 1e-8,
) -> Params:
    """Per-trajectory parameters (M, ...) after ``steps`` Adam steps on the one-step network
    loss (z at the posterior mean) over each trajectory's demonstration, from ``initial``."""

    def loss(p: Params, sx: torch.Tensor, sy: torch.Tensor) -> torch.Tensor:
        return loss_at(network, p, sx, sy, sx, sy, None).total

    gradient = vmap(grad(loss))
    params = batched(initial, support_x.shape[0])
    first = {name: torch.zeros_like(value) for name, value in params.items()}
    second = {name: torch.zeros_like(value) for name, value in params.items()}
    with torch.no_grad():
        for step in range(1, steps + 1):
            grads = gradient(params, support_x, support_y)
            for name, g in grads.items():
                first[name] = betas[0] * first[name] + (1 - betas[0]) * g
                second[name] = betas[1] * second[name] + (1 - betas[1]) * g.square()
                corrected = first[name] / (1 - betas[0] ** step)
                scale = (second[name] / (1 - betas[1] ** step)).sqrt() + eps
                params[name] = params[name] - lr * corrected / scale
    return params


def initial_parameters(network: TaskNetwork, seed: int) -> Params:
    """Fresh weights of ``network``'s shape from ``seed`` (the scheme of ``TaskNetwork``)."""
    fresh = TaskNetwork(network.config, torch.Generator().manual_seed(seed))
    return {name: value.detach() for name, value in fresh.named_parameters()}
