"""Savitzky-Golay smoothing with the window chosen by Stein's unbiased risk estimate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from exoadapt.smoothing import (
    noise_sigma,
    savgol_trace,
    savgol_with_gaps,
    sure_savgol,
    sure_savgol_many,
)

WINDOWS = tuple(range(5, 40, 2))


def _signal(frequency_hz: float, fps: float = 30.0, seconds: float = 10.0) -> np.ndarray:
    times = np.arange(0.0, seconds, 1.0 / fps)
    return np.stack([np.sin(2 * np.pi * frequency_hz * times), np.cos(times)], axis=1) * 0.2


@pytest.mark.parametrize(("length", "window", "polyorder"), [(40, 9, 2), (31, 31, 3), (12, 5, 2)])
def test_trace_is_the_smoothing_matrix_trace(length, window, polyorder):
    matrix = np.stack(
        [savgol_filter(np.eye(length)[i], window, polyorder) for i in range(length)], axis=1
    )
    assert savgol_trace(length, window, polyorder) == pytest.approx(np.trace(matrix))


def test_noise_level_is_recovered_from_the_data():
    rng = np.random.default_rng(1)
    for sigma in (0.002, 0.006):
        noisy = _signal(0.5) + rng.normal(0.0, sigma, (300, 2))
        assert noise_sigma(noisy) == pytest.approx(sigma, rel=0.1)
    with pytest.raises(ValueError, match="4 finite samples"):
        noise_sigma(np.array([[0.0], [np.nan], [1.0], [2.0]]))


def test_slow_motion_gets_a_longer_window_than_fast_motion():
    rng = np.random.default_rng(2)
    sigma = 0.005
    slow, fast = _signal(0.2), _signal(3.0)
    _, slow_window = sure_savgol(slow + rng.normal(0, sigma, slow.shape), sigma, WINDOWS, 2)
    _, fast_window = sure_savgol(fast + rng.normal(0, sigma, fast.shape), sigma, WINDOWS, 2)
    assert slow_window > fast_window > 1


def test_the_chosen_window_is_near_the_best_one_in_hindsight():
    rng = np.random.default_rng(3)
    sigma = 0.006
    truth = _signal(1.0)
    noisy = truth + rng.normal(0, sigma, truth.shape)
    smoothed, window = sure_savgol(noisy, sigma, WINDOWS, 2)
    errors = {w: np.mean((savgol_filter(noisy, w, 2, axis=0) - truth) ** 2) for w in WINDOWS}
    best = min(errors.values())
    assert np.mean((smoothed - truth) ** 2) <= 1.2 * best
    assert np.mean((smoothed - truth) ** 2) < 0.5 * np.mean((noisy - truth) ** 2)
    assert window in WINDOWS


def test_noise_free_data_is_left_alone_when_smoothing_would_only_distort():
    rng = np.random.default_rng(4)
    jagged = rng.normal(0.0, 1.0, (50, 3))  # no smooth part: smoothing cannot pay
    smoothed, window = sure_savgol(jagged, 0.01, WINDOWS, 2)
    assert window == 1 and np.array_equal(smoothed, jagged)
    smoothed[0, 0] = 99.0  # a copy, not the input
    assert jagged[0, 0] != 99.0


def test_non_finite_values_are_refused():
    values = np.ones((20, 3))
    values[4, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        sure_savgol(values, 0.01, WINDOWS, 2)


def _one_block_at_a_time(values, sigma, windows, polyorder):
    """The search written out for one block alone: the numbers sure_savgol_many must give."""
    baseline = values.size * sigma**2
    best_risk, best, best_window = baseline, values.copy(), 1
    for window in windows:
        if window % 2 == 0 or window <= polyorder or window > len(values):
            continue
        smoothed = savgol_filter(values, window, polyorder, axis=0)
        trace = savgol_trace(len(values), window, polyorder) * (values.size // len(values))
        risk = float(np.sum((values - smoothed) ** 2)) + 2 * sigma**2 * trace - baseline
        if risk < best_risk:
            best_risk, best, best_window = risk, smoothed, window
    return best, best_window


def test_blocks_smoothed_together_get_their_own_windows_and_the_same_numbers_as_alone():
    rng = np.random.default_rng(5)
    sigma = 0.004
    blocks = [
        _signal(frequency) + rng.normal(0, sigma, (300, 2)) for frequency in (0.2, 1.0, 3.0)
    ] + [rng.normal(0.0, 1.0, (300, 2))]  # no smooth part: left alone
    together = sure_savgol_many(blocks, sigma, WINDOWS, 2)
    windows = [window for _, window in together]
    assert windows[0] > windows[1] > windows[2] > 1 and windows[3] == 1
    for block, (smoothed, window) in zip(blocks, together, strict=True):
        alone, alone_window = _one_block_at_a_time(block, sigma, WINDOWS, 2)
        assert window == alone_window
        assert smoothed.tobytes() == alone.tobytes()  # bit for bit, not approximately
        assert sure_savgol(block, sigma, WINDOWS, 2)[0].tobytes() == alone.tobytes()
    assert sure_savgol_many([], sigma, WINDOWS, 2) == []


def test_savgol_with_gaps_is_savitzky_golay_where_nothing_is_missing():
    rng = np.random.default_rng(3)
    points = np.cumsum(rng.normal(0, 0.01, (60, 2, 3)), axis=0)
    fitted = savgol_with_gaps(points, 5, 2, max_gap=3)
    reference = savgol_filter(points, 11, 2, axis=0)
    np.testing.assert_allclose(fitted[5:-5], reference[5:-5], atol=1e-10)


def test_savgol_with_gaps_fills_short_holes_and_leaves_long_ones():
    t = np.arange(40, dtype=float)
    quadratic = np.stack([0.01 * t**2, -0.3 * t, np.full_like(t, 2.0)], axis=1)[:, None]
    points = quadratic.copy()
    points[10:13] = np.nan  # 3 frames: filled
    points[25:31] = np.nan  # 6 frames: left
    points[:2] = np.nan  # at the start: left
    fitted = savgol_with_gaps(points, 4, 2, max_gap=3)
    known = np.r_[2:25, 31:40]
    np.testing.assert_allclose(fitted[known], quadratic[known], atol=1e-9)
    np.testing.assert_allclose(fitted[10:13], quadratic[10:13], atol=1e-9)  # exact: a quadratic
    assert np.isnan(fitted[25:31]).all() and np.isnan(fitted[:2]).all()
