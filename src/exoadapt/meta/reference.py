"""Reference meta-gradients, task by task, to check ``exoadapt.meta.maml`` and to time it
against: an explicit ``torch.autograd.grad(create_graph=True)`` loop, and the same
computation with ``higher`` (the fair peer: ``higher`` cannot vmap, so it loops).

Both take exactly the inputs ``MAML.meta_loss`` takes (the batch and the (T, K, 2, latent)
noise) and compute the same objective: K plain SGD steps on the support loss, then the
query loss after the last step, averaged over the tasks.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from exoadapt.dataset.sampler import MetaBatch
from exoadapt.model.network import TaskNetwork, task_loss


def loop_meta_gradient(
    network: TaskNetwork,
    params: Mapping[str, torch.Tensor],
    batch: MetaBatch,
    noise: torch.Tensor,
    rates: float | torch.Tensor,
    *,
    names: tuple[str, ...] | None = None,
    first_order: bool = False,
    step_weights: torch.Tensor | None = None,
    extra: Mapping[str, torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """The meta gradient by plain autograd, one task at a time; towards ``params`` and the
    tensors in ``extra`` (e.g. learned rates). ``rates``: alpha or (K, len(names))."""
    names = names if names is not None else tuple(params)
    inputs = {**params, **(extra or {})}
    tasks, steps = noise.shape[0], noise.shape[1]
    total = 0.0
    for task in range(tasks):
        sx, sy = batch.support_x[task], batch.support_y[task]
        qx, qy = batch.query_x[task], batch.query_y[task]

        def loss(current: Mapping[str, torch.Tensor], x, y, z_noise, sx=sx, sy=sy):
            output = torch.func.functional_call(network, dict(current), (x, sx, sy, z_noise))
            return task_loss(output, y, network.config.beta, network.config.error_scale).total

        current = dict(params)
        query_losses = []
        for step in range(steps):
            support = loss(current, sx, sy, noise[task, step, 0])
            grads = torch.autograd.grad(
                support, [current[n] for n in names], create_graph=not first_order
            )
            current = dict(current)
            for index, (name, g) in enumerate(zip(names, grads, strict=True)):
                rate = rates[step, index] if isinstance(rates, torch.Tensor) else rates
                current[name] = current[name] - rate * g
            if step_weights is not None or step == steps - 1:
                query_losses.append(loss(current, qx, qy, noise[task, step, 1]))
        if step_weights is None:
            total = total + query_losses[-1]
        else:
            total = total + torch.dot(step_weights, torch.stack(query_losses))
    grads = torch.autograd.grad(total / tasks, list(inputs.values()), allow_unused=True)
    return {
        name: torch.zeros_like(value) if g is None else g
        for (name, value), g in zip(inputs.items(), grads, strict=True)
    }


def higher_meta_backward(
    network: TaskNetwork, batch: MetaBatch, noise: torch.Tensor, inner_lr: float
) -> float:
    """Accumulate the second-order meta gradient into ``network``'s ``.grad`` with
    ``higher`` (the usual pattern: one inner-loop context and one backward per task);
    returns the meta loss."""
    import higher

    tasks, steps = noise.shape[0], noise.shape[1]
    inner_optimiser = torch.optim.SGD(network.parameters(), lr=inner_lr)
    beta, scale = network.config.beta, network.config.error_scale
    meta_loss = 0.0
    for task in range(tasks):
        sx, sy = batch.support_x[task], batch.support_y[task]
        with higher.innerloop_ctx(
            network, inner_optimiser, copy_initial_weights=False, track_higher_grads=True
        ) as (functional, differentiable):
            for step in range(steps):
                support = task_loss(functional(sx, sx, sy, noise[task, step, 0]), sy, beta, scale)
                differentiable.step(support.total)
            output = functional(batch.query_x[task], sx, sy, noise[task, steps - 1, 1])
            query = task_loss(output, batch.query_y[task], beta, scale).total / tasks
            query.backward()
        meta_loss += float(query.detach())
    return meta_loss


def higher_meta_gradient(
    network: TaskNetwork, batch: MetaBatch, noise: torch.Tensor, inner_lr: float
) -> dict[str, torch.Tensor]:
    """``higher_meta_backward``'s gradient by parameter name (``.grad`` is reset first and
    left as it was found)."""
    saved = {name: p.grad for name, p in network.named_parameters()}
    for p in network.parameters():
        p.grad = None
    try:
        higher_meta_backward(network, batch, noise, inner_lr)
        return {name: p.grad.clone() for name, p in network.named_parameters()}
    finally:
        for name, p in network.named_parameters():
            p.grad = saved[name]
