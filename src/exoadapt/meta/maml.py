"""MAML on ``torch.func`` (DESIGN sections 1.5 and 5): the inner loop is a function of a
parameter dict, differentiated with ``torch.func.grad`` and batched over the tasks of a
meta-batch with ``torch.func.vmap``; the outer gradient is ordinary autograd through it.

Per task m, with support (Sx, Sy) and query (Qx, Qy), K inner steps:

    theta_0 = theta
    theta_{k+1} = theta_k - alpha_k * grad L(theta_k; support, noise_k)     k = 0 .. K-1
    meta loss   = mean_m L(theta_K; query | support)

``L`` is the network's task loss, MSE + beta * KL (``exoadapt.model.network``); for the query
loss the encoder still reads only the support set (with the adapted encoder weights) and
the query windows are predicted. The outer step is Adam with rate gamma on theta (and on
the learned inner rates, if any).

Options (``MAMLConfig``):

- ``first_order``: the inner gradients are treated as constants (detached), so the meta
  gradient is grad_{theta_K} L_query, the first-order approximation (FOMAML). Second order
  by default: the meta gradient runs through the inner gradients.
- ``learned_inner_lr``: alpha_k becomes one meta-learned rate per inner step and parameter
  tensor (MAML++'s LSLR), initialised to ``inner_lr`` and left unconstrained.
- ``multi_step_loss``: the meta loss is sum_k w_k L(theta_{k+1}; query), with the weights
  annealed from uniform to the last step alone over ``multi_step_anneal`` meta-steps
  (``multi_step_weights``; MAML++'s multi-step loss, a linear schedule).
- ``rollout_steps``: R > 1 makes every loss (the inner loop's on the support, the query
  loss, deployment's on the demonstration, pretraining's) the MSE of R-step
  autoregressive rollouts from the windows (``exoadapt.model.rollout``) instead of the
  next angle's: the evaluation scores 50-200 ms ahead, and a one-step error is a weak
  signal (at 100 Hz it is nearly constant velocity's). 1: the paper's one-step loss.
- ``adapted``: name prefixes of the parameters the inner loop adapts, all by default;
  ``("encoder.",)`` adapts only what sets z (the "adapt z only" ablation). The others
  still get meta gradients.

Randomness. The reparameterised z needs one noise vector per task, inner step and loss;
the learner draws them all up front, (T, K, 2, latent_dim), from its own
``torch.Generator`` and passes them into the vmapped function as a batched input. So the
vmapped function has no random operation (vmap runs with ``randomness="error"``, which
proves it), each task gets different noise, a seed alone fixes a training run, and a
reference implementation (``exoadapt.meta.reference``) can be fed exactly the same noise.

Deployment (``adapt``): one task, no vmap; K' (default 5) plain gradient steps on the
demonstration's windows with z at the posterior mean (no noise: the adapted network is a
deterministic function of the demonstration). Learned rates beyond the trained K reuse
the last step's rates.

Devices: the learner's tensors (weights, inner rates, Adam's moments) live on its
``device``; batches and noise are moved there, noise and initial weights drawn on the CPU
first so that every device starts from the same numbers (``exoadapt.meta.device``).
``state_dict`` is always on the CPU, so a checkpoint or a model file reads anywhere.

Threads: nothing here sets them; tiny networks run fastest on one thread
(``torch.set_num_threads(1)``), which the caller decides.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.func import functional_call, grad, vmap

from exoadapt.dataset.sampler import MetaBatch
from exoadapt.model.network import (
    LossParts,
    NetworkConfig,
    TaskNetwork,
    kl_to_standard_normal,
    task_loss,
)
from exoadapt.model.rollout import VelocityRule, rollout

Params = dict[str, torch.Tensor]


@dataclass(frozen=True)
class MAMLConfig:
    """The meta-learning rule and the shape of its meta-batches."""

    inner_steps: int = 5  # K, as many as at deployment
    inner_lr: float = 0.01  # alpha (0.05 diverged within 10 meta-steps on the dataset)
    outer_lr: float = 1e-3  # gamma, Adam's rate
    first_order: bool = False
    learned_inner_lr: bool = False
    multi_step_loss: bool = False
    multi_step_anneal: int = 500  # meta-steps from uniform weights to the last step alone
    adapted: tuple[str, ...] = ()  # name prefixes adapted in the inner loop; () = all
    tasks_per_batch: int = 16
    support_windows: int = 32
    query_windows: int = 32
    deploy_steps: int = 5  # inner steps on the user's demonstration
    # The losses' horizon: the MSE of R-step autoregressive rollouts from each window
    # (1: the next angle only, the paper's loss).
    rollout_steps: int = 1
    # Rescale each inner step's gradient to at most this norm (None: never). Rollout losses
    # vary a hundredfold between tasks (fast ones diverge at a rate slow ones need).
    inner_max_grad_norm: float | None = None
    max_grad_norm: float | None = None  # clip the meta gradient's norm; None: no clipping

    def __post_init__(self) -> None:
        counts = {
            "inner_steps": self.inner_steps,
            "tasks_per_batch": self.tasks_per_batch,
            "support_windows": self.support_windows,
            "query_windows": self.query_windows,
            "deploy_steps": self.deploy_steps,
            "multi_step_anneal": self.multi_step_anneal,
            "rollout_steps": self.rollout_steps,
        }
        for name, value in counts.items():
            if value < 1:
                raise ValueError(f"maml.{name} must be at least 1, got {value}")
        for name in ("inner_lr", "outer_lr"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"maml.{name} must be positive, got {value}")
        for name in ("max_grad_norm", "inner_max_grad_norm"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"maml.{name} must be positive, got {value}")


@dataclass(frozen=True)
class MetaStepMetrics:
    """One meta-step, averaged over its tasks (losses on normalised angles)."""

    step: int  # meta-steps done before this one
    meta_loss: float  # the objective minimised (weighted over steps with multi_step_loss)
    query_loss: float  # query MSE + beta KL after the last inner step
    query_mse: float
    query_kl: float
    support_loss_before: float  # support loss at theta (before adaptation)
    support_loss_last: float  # support loss at theta_{K-1} (before the last update)
    grad_norm: float  # of the meta gradient, before any clipping


# --- Pure functions over a parameter dict ------------------------------------------------
def adapted_names(network: nn.Module, prefixes: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Names of the parameters the inner loop adapts (all if ``prefixes`` is empty)."""
    names = tuple(
        name for name, _ in network.named_parameters() if not prefixes or name.startswith(prefixes)
    )
    if not names:
        raise ValueError(f"no parameter name starts with any of {prefixes}")
    return names


def multi_step_weights(
    steps: int, meta_step: int, anneal: int, device: torch.device | None = None
) -> torch.Tensor:
    """(steps,) weights of the query losses after each inner step: uniform at meta-step 0,
    the earlier steps' weights falling linearly to 0 by ``anneal``, the last step taking
    the rest."""
    early = max(0.0, 1.0 - meta_step / anneal) / steps
    weights = torch.full((steps,), early, device=device)
    weights[-1] = 1.0 - early * (steps - 1)
    return weights


def draw_noise(generator: torch.Generator, tasks: int, steps: int, latent: int) -> torch.Tensor:
    """(tasks, steps, 2, latent) standard normal: [:, k, 0] for the support loss at inner
    step k, [:, k, 1] for the query loss after it."""
    return torch.randn(tasks, steps, 2, latent, generator=generator)


def loss_at(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    x: torch.Tensor,
    y: torch.Tensor,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    noise: torch.Tensor | None,
) -> LossParts:
    """One task's loss on (x, y), the encoder reading the support set, at ``params``."""
    output = functional_call(network, dict(params), (x, support_x, support_y, noise))
    return task_loss(output, y, network.config.beta, network.config.error_scale)


def rollout_predictions(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    x: torch.Tensor,
    steps: int,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    noise: torch.Tensor | None,
    rule: VelocityRule,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One task's R-step rollouts (N, steps) from windows x (N, window, 2), normalised, with
    one z for the whole rollout; and (mean, logvar) of q(z | support)."""
    mean, logvar = encode(network, params, support_x, support_y)
    z = mean if noise is None else mean + torch.exp(0.5 * logvar) * noise
    predicted = rollout(lambda window: predict(network, params, window, z), x, steps, rule)
    return predicted, mean, logvar


def rollout_loss_at(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    x: torch.Tensor,
    future: torch.Tensor,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    noise: torch.Tensor | None,
    rule: VelocityRule,
) -> LossParts:
    """One task's loss on the rollouts from windows x against the true normalised angles
    ``future`` (N, R): the MSE over all N x R forecasts in the network's error scale, plus
    beta KL."""
    predicted, mean, logvar = rollout_predictions(
        network, params, x, future.shape[-1], support_x, support_y, noise, rule
    )
    mse = torch.mean((predicted - future).square())
    kl = kl_to_standard_normal(mean, logvar)
    config = network.config
    return LossParts(mse / config.error_scale**2 + config.beta * kl, mse, kl)


def windows_loss_at(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    x: torch.Tensor,
    y: torch.Tensor,
    future: torch.Tensor | None,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    noise: torch.Tensor | None,
    rule: VelocityRule | None,
) -> LossParts:
    """One task's loss on windows x: one step against y (``rule`` None), or the rollout
    against ``future`` (N, R)."""
    if rule is None:
        return loss_at(network, params, x, y, support_x, support_y, noise)
    if future is None:
        raise ValueError("a rollout loss needs the windows' future angles")
    return rollout_loss_at(network, params, x, future, support_x, support_y, noise, rule)


def _rate(rates: float | torch.Tensor, step: int, index: int) -> float | torch.Tensor:
    if isinstance(rates, torch.Tensor):
        return rates[min(step, rates.shape[0] - 1), index]
    return rates


def inner_loop(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    names: tuple[str, ...],
    rates: float | torch.Tensor,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    noises: torch.Tensor | None,
    steps: int,
    *,
    first_order: bool = False,
    support_future: torch.Tensor | None = None,
    rule: VelocityRule | None = None,
    max_grad_norm: float | None = None,
) -> tuple[list[Params], torch.Tensor]:
    """One task's inner loop: the parameters after each of ``steps`` gradient steps on the
    support loss, and the support loss at each step before its update, (steps,).
    ``max_grad_norm``: each step's gradient (over the adapted tensors) is scaled down to
    at most that norm, differentiably.

    ``rates``: alpha, or (K, len(names)) per step and adapted tensor (steps past K use
    row K-1). ``noises``: (steps, latent) noise for z, or None for the posterior mean.
    With ``rule``, the support loss is the rollout loss over ``support_future`` (N, R).
    """

    def support_loss(trainable: Params, current: Params, noise: torch.Tensor | None):
        parts = windows_loss_at(
            network,
            {**current, **trainable},
            support_x,
            support_y,
            support_future,
            support_x,
            support_y,
            noise,
            rule,
        )
        return parts.total, parts.total

    gradient = grad(support_loss, has_aux=True)
    current: Params = dict(params)
    trajectory, losses = [], []
    for step in range(steps):
        trainable = {name: current[name] for name in names}
        noise = None if noises is None else noises[step]
        grads, loss = gradient(trainable, current, noise)
        if first_order:
            # Constants for the outer gradient: theta_{k+1} depends on theta_k only
            # through the identity (and on a learned rate).
            grads = {name: g.detach() for name, g in grads.items()}
        if max_grad_norm is not None:
            norm = torch.sqrt(sum(g.square().sum() for g in grads.values()))
            factor = torch.clamp(max_grad_norm / (norm + 1e-12), max=1.0)
            grads = {name: g * factor for name, g in grads.items()}
        current = dict(current)
        for index, name in enumerate(names):
            current[name] = current[name] - _rate(rates, step, index) * grads[name]
        trajectory.append(current)
        losses.append(loss)
    return trajectory, torch.stack(losses)


def task_meta_loss(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    names: tuple[str, ...],
    rates: float | torch.Tensor,
    step_weights: torch.Tensor | None,
    first_order: bool,
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    query_x: torch.Tensor,
    query_y: torch.Tensor,
    support_future: torch.Tensor,
    query_future: torch.Tensor,
    noise: torch.Tensor,
    rule: VelocityRule | None = None,
    inner_max_grad_norm: float | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One task: (objective, final query LossParts as a (3,) tensor, support losses (K,)).

    ``step_weights`` (K,) weighs the query loss after every inner step (multi-step loss);
    None scores the last step only, the only query loss then computed."""
    steps = noise.shape[0]
    trajectory, support_losses = inner_loop(
        network,
        params,
        names,
        rates,
        support_x,
        support_y,
        noise[:, 0],
        steps,
        first_order=first_order,
        support_future=support_future,
        rule=rule,
        max_grad_norm=inner_max_grad_norm,
    )

    def query(step: int) -> LossParts:
        return windows_loss_at(
            network,
            trajectory[step],
            query_x,
            query_y,
            query_future,
            support_x,
            support_y,
            noise[step, 1],
            rule,
        )

    final = query(steps - 1)
    objective = final.total
    if step_weights is not None:
        earlier = [query(step).total for step in range(steps - 1)]
        objective = torch.dot(step_weights, torch.stack([*earlier, final.total]))
    return objective, torch.stack(list(final)), support_losses


def adapt(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    support_x: torch.Tensor,
    support_y: torch.Tensor,
    *,
    steps: int = 5,
    rates: float | torch.Tensor = 0.01,
    names: tuple[str, ...] | None = None,
    support_future: torch.Tensor | None = None,
    rule: VelocityRule | None = None,
    max_grad_norm: float | None = None,
) -> Params:
    """Deployment: ``steps`` inner steps on one demonstration's windows (support_x
    (N, window, 2), support_y (N,)), z at the posterior mean; the rollout loss over
    ``support_future`` (N, R) with ``rule``, as the model was trained. Returns detached
    parameters (copies of ``params`` for ``steps=0``)."""
    if steps < 0:
        raise ValueError(f"steps must be non-negative, got {steps}")
    if steps == 0:
        return {name: value.detach().clone() for name, value in params.items()}
    names = names if names is not None else tuple(params)
    # torch.func.grad still differentiates under an outer no_grad; no_grad only keeps
    # autograd from recording a graph back to the given (meta-)parameters.
    with torch.no_grad():
        trajectory, _ = inner_loop(
            network,
            params,
            names,
            rates,
            support_x,
            support_y,
            None,
            steps,
            support_future=support_future,
            rule=rule,
            max_grad_norm=max_grad_norm,
        )
    return {name: value.detach() for name, value in trajectory[-1].items()}


def encode(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    support_x: torch.Tensor,
    support_y: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, logvar) of q(z | support) at ``params``."""
    encoder = {k.removeprefix("encoder."): v for k, v in params.items() if k.startswith("encoder.")}
    return functional_call(network.encoder, encoder, (support_x, support_y))


def predict(
    network: TaskNetwork, params: Mapping[str, torch.Tensor], x: torch.Tensor, z: torch.Tensor
) -> torch.Tensor:
    """Normalised angle (N,) for windows x (N, window, 2) given z, at ``params``."""
    predictor = {
        k.removeprefix("predictor."): v for k, v in params.items() if k.startswith("predictor.")
    }
    return functional_call(network.predictor, predictor, (x, z))


def on_cpu(tree: Any) -> Any:
    """A copy of ``tree`` (dicts, lists, tuples, tensors, plain values) with every tensor a
    CPU copy: what a checkpoint holds, whichever device the run used."""
    if isinstance(tree, torch.Tensor):
        return tree.detach().to("cpu", copy=True)
    if isinstance(tree, Mapping):
        return {key: on_cpu(value) for key, value in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(on_cpu(value) for value in tree)
    return tree


# --- The learner: state, outer optimiser, the edges ---------------------------------------
class MAML:
    """Meta-parameters, their Adam optimiser and the one generator every random number of
    a run comes from (initial weights, then the z noise of each meta-step)."""

    def __init__(
        self,
        network_config: NetworkConfig,
        config: MAMLConfig,
        seed: int,
        velocity: VelocityRule | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        """``velocity``: the data's rule for a rolled sample's dq, needed (only) when
        ``config.rollout_steps`` > 1. ``device``: where the meta-parameters live and the
        arithmetic runs (the weights are drawn on the CPU, then moved)."""
        if seed < 0:
            raise ValueError(f"seed must be non-negative, got {seed}")
        if config.rollout_steps > 1 and (velocity is None or network_config.horizon != 1):
            raise ValueError(
                f"maml.rollout_steps={config.rollout_steps} rolls out a one-step network "
                "(model.horizon 1) and needs the data's velocity rule"
            )
        self.config = config
        # None: one-step query loss.
        self.rule = velocity if config.rollout_steps > 1 else None
        self.device = torch.device(device)
        self.generator = torch.Generator().manual_seed(seed)  # on the CPU, for every device
        self.network = TaskNetwork(network_config, self.generator).to(self.device)
        self.names = adapted_names(self.network, config.adapted)
        self.inner_lrs: nn.Parameter | None = None
        if config.learned_inner_lr:
            self.inner_lrs = nn.Parameter(
                torch.full(
                    (config.inner_steps, len(self.names)), config.inner_lr, device=self.device
                )
            )
        self.optimizer = torch.optim.Adam(self.meta_parameters(), lr=config.outer_lr)
        self.steps_done = 0
        self._batched_loss: Callable[..., Any] = vmap(
            self._task_meta_loss,
            in_dims=(None, None, None, 0, 0, 0, 0, 0, 0, 0),
            randomness="error",
        )

    def meta_parameters(self) -> list[torch.Tensor]:
        extra = [] if self.inner_lrs is None else [self.inner_lrs]
        return [*self.network.parameters(), *extra]

    def params(self) -> Params:
        """The network's parameters by name (the live tensors, not copies)."""
        return dict(self.network.named_parameters())

    def rates(self) -> float | torch.Tensor:
        return self.config.inner_lr if self.inner_lrs is None else self.inner_lrs

    def _task_meta_loss(
        self,
        params,
        rates,
        weights,
        support_x,
        support_y,
        query_x,
        query_y,
        support_future,
        query_future,
        noise,
    ):
        return task_meta_loss(
            self.network,
            params,
            self.names,
            rates,
            weights,
            self.config.first_order,
            support_x,
            support_y,
            query_x,
            query_y,
            support_future,
            query_future,
            noise,
            self.rule,
            self.config.inner_max_grad_norm,
        )

    def futures(self, batch: MetaBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """The support and query targets the objective reads: (T, S, R) and (T, Q, R) for a
        rollout loss (the batch must come from a sampler with that ``rollout_steps``), the
        one-step targets as (T, n, 1) otherwise."""
        if self.rule is None:
            return batch.support_y.unsqueeze(-1), batch.query_y.unsqueeze(-1)
        steps = self.config.rollout_steps
        for name in ("support_future", "query_future"):
            future = getattr(batch, name)
            if future is None or future.shape[-1] != steps:
                got = None if future is None else tuple(future.shape)
                raise ValueError(
                    f"maml.rollout_steps={steps} needs {name} (T, n, {steps}) in the "
                    f"batch, got {got}: sample with rollout_steps={steps}"
                )
        return batch.support_future, batch.query_future

    def draw_noise(self) -> torch.Tensor:
        latent = self.network.config.latent_dim
        return draw_noise(
            self.generator, self.config.tasks_per_batch, self.config.inner_steps, latent
        )  # on the CPU: meta_loss moves it

    def meta_loss(
        self, batch: MetaBatch, noise: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The meta-objective (mean over tasks) at the current parameters, differentiable
        towards them, and its parts per task."""
        self._check(batch, noise)
        batch, noise = batch.to(self.device), noise.to(self.device)
        weights = None
        if self.config.multi_step_loss:
            weights = multi_step_weights(
                self.config.inner_steps,
                self.steps_done,
                self.config.multi_step_anneal,
                self.device,
            )
        objective, query, support = self._batched_loss(
            self.params(),
            self.rates(),
            weights,
            batch.support_x,
            batch.support_y,
            batch.query_x,
            batch.query_y,
            *self.futures(batch),
            noise,
        )
        parts = {"objective": objective, "query": query, "support": support}
        return objective.mean(), parts

    def meta_gradient(self, batch: MetaBatch, noise: torch.Tensor) -> dict[str, torch.Tensor]:
        """d meta_loss / d meta-parameters by name (``inner_lrs`` too, if learned); no step."""
        loss, _ = self.meta_loss(batch, noise)
        named = {
            **self.params(),
            **({} if self.inner_lrs is None else {"inner_lrs": self.inner_lrs}),
        }
        grads = torch.autograd.grad(loss, list(named.values()), allow_unused=True)
        return {
            name: torch.zeros_like(value) if g is None else g
            for (name, value), g in zip(named.items(), grads, strict=True)
        }

    def _outer_update(self, loss: torch.Tensor) -> float:
        """Adam on ``loss``'s gradient (clipped to ``max_grad_norm``); its norm before."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(
            self.meta_parameters(), self.config.max_grad_norm or math.inf
        )
        self.optimizer.step()
        return float(norm)

    def meta_step(self, batch: MetaBatch) -> MetaStepMetrics:
        """One outer step on ``batch`` with freshly drawn noise."""
        loss, parts = self.meta_loss(batch, self.draw_noise())
        norm = self._outer_update(loss)
        query = parts["query"].detach().mean(dim=0)
        support = parts["support"].detach().mean(dim=0)
        metrics = MetaStepMetrics(
            step=self.steps_done,
            meta_loss=float(loss.detach()),
            query_loss=float(query[0]),
            query_mse=float(query[1]),
            query_kl=float(query[2]),
            support_loss_before=float(support[0]),
            support_loss_last=float(support[-1]),
            grad_norm=norm,
        )
        self.steps_done += 1
        return metrics

    def pretrain_loss(
        self, batch: MetaBatch, noise: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The fine-tuning baseline's objective at the current parameters, differentiable
        towards them: no inner loop; the network loss (MSE + beta KL) at theta on every
        window of the batch, support and query pooled, each task's encoder reading its
        support windows, its z from ``noise`` (T, latent). Also its parts: the squared
        errors (T, S + Q), support windows first, and the KL per task (T,)."""
        self._check_batch(batch)
        batch, noise = batch.to(self.device), noise.to(self.device)
        beta = self.network.config.beta
        scale = self.network.config.error_scale**2  # as task_loss measures the errors
        pooled_x = torch.cat([batch.support_x, batch.query_x], dim=1)
        pooled_y = torch.cat([batch.support_y, batch.query_y], dim=1)
        params = self.params()

        def per_task(x, support_x, support_y, z_noise):
            output = functional_call(self.network, params, (x, support_x, support_y, z_noise))
            return output.prediction, kl_to_standard_normal(output.mean, output.logvar)

        predictions, kls = vmap(per_task, randomness="error")(
            pooled_x, batch.support_x, batch.support_y, noise
        )
        errors = (predictions - pooled_y).square()
        if self.rule is not None:
            # Every window is scored on its rollout, as in the meta-objective.
            pooled_future = torch.cat(self.futures(batch), dim=1)
            errors = self._rollout_errors(params, pooled_x, pooled_future, batch, noise)
        loss = errors.mean() / scale + beta * kls.mean()  # = the mean of the tasks' losses
        return loss, errors, kls

    def pretrain_step(self, batch: MetaBatch) -> MetaStepMetrics:
        """One step of ordinary training on ``batch`` (``pretrain_loss``), z drawn once
        per task. The same optimiser, rate, clipping and generator as ``meta_step``, so
        checkpoints and resuming work alike. In the metrics, ``meta_loss`` is the pooled
        objective, ``query_loss`` (and its parts) the query windows' share and the support
        losses the support windows' (both at theta)."""
        latent, beta = self.network.config.latent_dim, self.network.config.beta
        scale = self.network.config.error_scale**2
        # One z per task, as the encoder reads one support set per task.
        noise = torch.randn(self.config.tasks_per_batch, latent, generator=self.generator)
        loss, errors, kls = self.pretrain_loss(batch, noise)
        norm = self._outer_update(loss)
        support_count = batch.support_x.shape[1]
        with torch.no_grad():
            support_mse = errors[:, :support_count].mean()
            query_mse = errors[:, support_count:].mean()
            kl = kls.mean()
        metrics = MetaStepMetrics(
            step=self.steps_done,
            meta_loss=float(loss.detach()),
            query_loss=float(query_mse / scale + beta * kl),
            query_mse=float(query_mse),
            query_kl=float(kl),
            support_loss_before=float(support_mse / scale + beta * kl),
            support_loss_last=float(support_mse / scale + beta * kl),
            grad_norm=norm,
        )
        self.steps_done += 1
        return metrics

    def adapt(
        self,
        support_x: torch.Tensor,
        support_y: torch.Tensor,
        steps: int | None = None,
        support_future: torch.Tensor | None = None,
    ) -> Params:
        """Deployment adaptation from the current meta-parameters and rates (the
        module-level ``adapt``); ``steps`` defaults to ``deploy_steps``; ``support_future``
        (N, R) for a model trained with a rollout loss. The adapted parameters are on
        the learner's device."""
        rates = self.rates()
        rates = rates.detach() if isinstance(rates, torch.Tensor) else rates
        if support_future is not None:
            support_future = support_future.to(self.device)
        return adapt(
            self.network,
            self.params(),
            support_x.to(self.device),
            support_y.to(self.device),
            steps=self.config.deploy_steps if steps is None else steps,
            rates=rates,
            names=self.names,
            support_future=support_future,
            rule=self.rule,
            max_grad_norm=self.config.inner_max_grad_norm,
        )

    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs to continue bit for bit, as copies on the CPU."""
        return on_cpu(
            {
                "network": self.network.state_dict(),
                "inner_lrs": None if self.inner_lrs is None else self.inner_lrs.detach(),
                "optimizer": self.optimizer.state_dict(),
                "generator": self.generator.get_state(),
                "steps_done": self.steps_done,
            }
        )

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict``'s state (from any device) onto the learner's device."""
        self.network.load_state_dict(state["network"])
        if (state["inner_lrs"] is None) != (self.inner_lrs is None):
            raise ValueError("the state's learned inner rates do not match maml.learned_inner_lr")
        if self.inner_lrs is not None:
            with torch.no_grad():
                self.inner_lrs.copy_(state["inner_lrs"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.steps_done = int(state["steps_done"])

    def _rollout_errors(
        self,
        params: Params,
        x: torch.Tensor,
        future: torch.Tensor,
        batch: MetaBatch,
        noise: torch.Tensor,
    ) -> torch.Tensor:
        """(T, N) squared rollout errors of windows x (T, N, window, 2) against future
        (T, N, R), averaged over the R steps, each task's z from its support windows and
        noise (T, latent)."""
        network, rule = self.network, self.rule
        assert rule is not None

        def per_task(task_x, task_future, support_x, support_y, z_noise):
            predicted, _, _ = rollout_predictions(
                network, params, task_x, task_future.shape[-1], support_x, support_y,
                z_noise, rule,
            )  # fmt: skip
            return (predicted - task_future).square().mean(dim=-1)

        return vmap(per_task, randomness="error")(
            x, future, batch.support_x, batch.support_y, noise
        )

    def _check(self, batch: MetaBatch, noise: torch.Tensor) -> None:
        self._check_batch(batch)
        latent = self.network.config.latent_dim
        config = self.config
        if tuple(noise.shape) != (config.tasks_per_batch, config.inner_steps, 2, latent):
            raise ValueError(f"noise has shape {tuple(noise.shape)}")

    def _check_batch(self, batch: MetaBatch) -> None:
        config, window = self.config, self.network.config.window
        expected = {
            "support_x": (config.tasks_per_batch, config.support_windows, window, 2),
            "support_y": (config.tasks_per_batch, config.support_windows),
            "query_x": (config.tasks_per_batch, config.query_windows, window, 2),
            "query_y": (config.tasks_per_batch, config.query_windows),
        }
        for name, shape in expected.items():
            if tuple(getattr(batch, name).shape) != shape:
                raise ValueError(
                    f"batch.{name} has shape {tuple(getattr(batch, name).shape)}, the config "
                    f"asks for {shape} (tasks, windows, window, features)"
                )
