"""The autoregressive rollout shared by the multi-step training loss and the evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from exoadapt.dataset.windows import Normalisation
from exoadapt.model.rollout import VelocityRule, rollout

NORM = Normalisation(q_mean=1.1, q_std=0.5, dq_mean=0.2, dq_std=0.7)
RATE = 100.0


def recorded_windows(q: np.ndarray, window: int) -> torch.Tensor:
    """Every window of a recorded angle sequence, with dq the backward difference."""
    dq = np.diff(q) * RATE
    features = NORM.features(q[1:], dq)
    starts = np.arange(len(features) - window + 1)
    return torch.from_numpy(features[starts[:, None] + np.arange(window)])


def test_fed_the_true_angles_a_rollout_rebuilds_the_recorded_windows():
    q = 1.0 + 0.4 * np.sin(np.linspace(0, 3, 40))
    windows = recorded_windows(q, 6)
    seen = []

    def true_next(window: torch.Tensor) -> torch.Tensor:
        seen.append(window)
        return windows[len(seen), -1, 0].expand(window.shape[:-2])

    rule = VelocityRule.of(NORM, RATE)
    predicted = rollout(true_next, windows[:1], 5, rule)
    torch.testing.assert_close(predicted[0], windows[1:6, -1, 0])
    for step, window in enumerate(seen):
        torch.testing.assert_close(window[0], windows[step], atol=1e-5, rtol=0)


def test_the_velocity_rule_is_the_backward_difference_in_normalised_units():
    rule = VelocityRule.of(NORM, RATE)
    q_last, q_next = 0.9, 0.93
    normalised = rule.gain * (NORM.angle(q_next) - NORM.angle(q_last)) + rule.offset
    velocity = (q_next - q_last) * RATE
    assert normalised == pytest.approx((velocity - NORM.dq_mean) / NORM.dq_std)
    with pytest.raises(ValueError):
        rollout(lambda w: w[..., -1, 0], torch.zeros(1, 3, 2), 0, rule)
