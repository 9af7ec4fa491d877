"""Autoregressive rollouts of a one-step predictor, in the network's normalised units.

A window holds normalised (q, dq) samples, oldest first. One step predicts the next
normalised angle; the rolled window appends it with its velocity, the dataset's own
definition of dq, the backward difference ``dq = (q_next - q_last) * rate`` (causal). In
normalised units that is affine in the difference of normalised angles:

    dq_n = (q_n_next - q_n_last) * q_std * rate / dq_std - dq_mean / dq_std

(``VelocityRule``), so a rolled window is built exactly like a recorded one. Training
(the multi-step query loss of ``exoadapt.meta.maml``) and evaluation
(``exoadapt.evaluation.forecast``) roll out through this one function.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from exoadapt.dataset.windows import Normalisation

Step = Callable[[torch.Tensor], torch.Tensor]  # (..., window, 2) -> (...,) normalised angle


@dataclass(frozen=True)
class VelocityRule:
    """The normalised velocity of a new sample from the normalised angle step to it."""

    gain: float  # q_std * rate / dq_std
    offset: float  # -dq_mean / dq_std

    @classmethod
    def of(cls, normalisation: Normalisation, rate_hz: float) -> VelocityRule:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        return cls(
            gain=normalisation.q_std * rate_hz / normalisation.dq_std,
            offset=-normalisation.dq_mean / normalisation.dq_std,
        )


def rollout(step: Step, x: torch.Tensor, steps: int, rule: VelocityRule) -> torch.Tensor:
    """(..., steps) normalised angles 1 .. steps samples after the windows x (..., window, 2)."""
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    window, last = x, x[..., -1, 0]
    ahead = []
    for number in range(steps):
        angle = step(window)
        ahead.append(angle)
        if number + 1 < steps:  # the last prediction needs no window after it
            velocity = (angle - last) * rule.gain + rule.offset
            sample = torch.stack([angle, velocity], dim=-1).to(window.dtype)
            window = torch.cat([window[..., 1:, :], sample.unsqueeze(-2)], dim=-2)
            last = angle
    return torch.stack(ahead, dim=-1)
