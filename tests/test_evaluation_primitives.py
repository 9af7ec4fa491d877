"""The ProMP-conditioning baseline: the library's conditioning, forecasts, inputs."""

from __future__ import annotations

import numpy as np
import pytest

from exoadapt.evaluation.primitives import (
    ConditionedProMP,
    ProMPSettings,
    fit_promp,
    segment_starts,
)

RATE_HZ = 100.0
WINDOW = 20
HORIZONS = (1, 5, 10, 20)


def sinusoid(seconds: float = 10.0, level: float = 1.0) -> np.ndarray:
    """Elbow angle of a steady 0.5 Hz, 0.8 rad swing, sampled at 100 Hz."""
    t = np.arange(round(seconds * RATE_HZ)) / RATE_HZ
    return level + 0.8 * np.sin(2 * np.pi * 0.5 * t)


def windows_and_truth(q: np.ndarray, start: int) -> tuple[np.ndarray, np.ndarray]:
    """Every window of q from ``start`` on with the angles HORIZONS after its end."""
    first = np.arange(start, len(q) - WINDOW - max(HORIZONS) + 1)
    observed = q[first[:, None] + np.arange(WINDOW)]
    truth = q[first[:, None] + WINDOW - 1 + np.asarray(HORIZONS)]
    return observed, truth


def irregular_demo(n: int = 300) -> np.ndarray:
    t = np.arange(n) / RATE_HZ
    return 1.2 + 0.5 * np.sin(2 * np.pi * 0.7 * t) + 0.2 * np.sin(2 * np.pi * 1.9 * t + 1.0)


@pytest.mark.parametrize("relative", [False, True])
def test_batched_conditioning_matches_library_sequential(relative: bool) -> None:
    window, horizons = 8, (1, 3, 6)
    settings = ProMPSettings(n_weights_per_dim=6, observation_var=1e-4, relative=relative)
    model = fit_promp(irregular_demo(), window, horizons, settings)
    q = irregular_demo(400) + 0.05
    observed = np.stack([q[s : s + window] for s in (310, 337, 362)])

    weights = model.conditioned_weight_mean(observed)
    forecast = model.forecast(observed)
    for row, window_q in enumerate(observed):
        level = window_q[-1] if relative else 0.0
        promp = model.library_promp()
        for i, y in enumerate(window_q - level):
            promp = promp.condition_position(
                np.array([y]), y_cov=np.array([[settings.observation_var]]), t=model.times[i]
            )
        np.testing.assert_allclose(weights[row], promp.weight_mean, rtol=0, atol=1e-6)
        mean = promp.mean_trajectory(model.times.copy())[model.forecast_rows, 0] + level
        np.testing.assert_allclose(forecast[row], mean, rtol=0, atol=1e-6)


def test_forecast_of_a_sinusoid_beats_zero_order_hold() -> None:
    q = sinusoid()
    model = fit_promp(q[:600], WINDOW, HORIZONS, ProMPSettings())
    observed, truth = windows_and_truth(q, 600)
    promp_rmse = np.sqrt(np.mean((model.forecast(observed) - truth) ** 2, axis=0))
    hold_rmse = np.sqrt(np.mean((observed[:, -1:] - truth) ** 2, axis=0))
    ten = HORIZONS.index(10)
    assert promp_rmse[ten] / hold_rmse[ten] < 0.05
    assert np.all(promp_rmse / hold_rmse < 0.1)


def test_relative_forecast_follows_a_level_shift() -> None:
    q = sinusoid()
    settings = ProMPSettings(relative=True)
    model = fit_promp(q[:600], WINDOW, HORIZONS, settings)
    observed, truth = windows_and_truth(q + 0.4, 600)  # the query sits 0.4 rad higher
    rmse = np.sqrt(np.mean((model.forecast(observed) - truth) ** 2, axis=0))
    hold_rmse = np.sqrt(np.mean((observed[:, -1:] - truth) ** 2, axis=0))
    assert np.all(rmse / hold_rmse < 0.1)
    np.testing.assert_allclose(
        model.forecast(observed + 0.3), model.forecast(observed) + 0.3, rtol=0, atol=1e-9
    )


def test_forecast_reads_only_its_own_window() -> None:
    q = irregular_demo(600)
    model = fit_promp(q[:300], WINDOW, HORIZONS, ProMPSettings())
    observed, _ = windows_and_truth(q, 300)
    forecast = model.forecast(observed)
    # the same window alone, in another batch, or repeated gives the same forecast
    np.testing.assert_allclose(model.forecast(observed[5:6])[0], forecast[5], rtol=0, atol=1e-12)
    order = np.random.default_rng(0).permutation(len(observed))
    np.testing.assert_allclose(model.forecast(observed[order]), forecast[order], atol=1e-12)
    repeated = model.forecast(np.stack([observed[7], observed[40], observed[7]]))
    np.testing.assert_allclose(repeated[0], repeated[2], rtol=0, atol=1e-12)
    # the input is not changed
    before = observed.copy()
    model.forecast(observed)
    np.testing.assert_array_equal(observed, before)


def test_fit_is_deterministic_and_immutable() -> None:
    demo = irregular_demo()
    first = fit_promp(demo, WINDOW, HORIZONS, ProMPSettings(max_segments=50))
    second = fit_promp(demo, WINDOW, HORIZONS, ProMPSettings(max_segments=50))
    assert isinstance(first, ConditionedProMP)
    assert first.n_segments == 50
    np.testing.assert_array_equal(first.forecast_gain, second.forecast_gain)
    np.testing.assert_array_equal(first.forecast_offset, second.forecast_offset)
    assert first.forecast_gain.shape == (len(HORIZONS), WINDOW)
    with pytest.raises(ValueError):
        first.forecast_gain[0, 0] = 1.0


def test_segment_starts_stride_and_even_thinning() -> None:
    np.testing.assert_array_equal(segment_starts(50, 40, 3, 100), [0, 3, 6, 9])
    np.testing.assert_array_equal(segment_starts(40, 40, 1, 100), [0])
    thinned = segment_starts(1040, 40, 1, 5)  # 1001 starts, 5 kept
    np.testing.assert_array_equal(thinned, [0, 250, 500, 750, 1000])
    many = segment_starts(1000, 40, 1, 500)
    assert len(many) == 500 and np.all(np.diff(many) >= 1)
    assert segment_starts(1000, 40, 1, 1).tolist() == [0]


def test_shortest_demonstration_fits_one_segment() -> None:
    demo = irregular_demo(WINDOW + max(HORIZONS))
    model = fit_promp(demo, WINDOW, HORIZONS, ProMPSettings())
    assert model.n_segments == 1
    assert np.all(np.isfinite(model.forecast(demo[None, :WINDOW])))


@pytest.mark.parametrize(
    ("support", "match"),
    [
        (np.ones(WINDOW + max(HORIZONS) - 1), "fewer than one segment"),
        (np.r_[np.ones(50), np.nan], "non-finite"),
        (np.r_[np.ones(50), np.inf], "non-finite"),
        (np.ones((50, 2)), "one trajectory"),
    ],
)
def test_bad_demonstrations_are_refused(support: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        fit_promp(support, WINDOW, HORIZONS, ProMPSettings())


def test_bad_windows_horizons_and_queries_are_refused() -> None:
    demo = irregular_demo()
    with pytest.raises(ValueError, match="window"):
        fit_promp(demo, 0, HORIZONS, ProMPSettings())
    with pytest.raises(ValueError, match="horizons"):
        fit_promp(demo, WINDOW, (), ProMPSettings())
    with pytest.raises(ValueError, match="horizons"):
        fit_promp(demo, WINDOW, (0, 5), ProMPSettings())
    model = fit_promp(demo, WINDOW, HORIZONS, ProMPSettings(max_segments=20))
    with pytest.raises(ValueError, match="observed_q must be"):
        model.forecast(demo[:WINDOW])
    with pytest.raises(ValueError, match="observed_q must be"):
        model.forecast(np.ones((3, WINDOW + 1)))
    with pytest.raises(ValueError, match="non-finite"):
        model.forecast(np.full((2, WINDOW), np.nan))


@pytest.mark.parametrize(
    "values",
    [
        {"n_weights_per_dim": 1},
        {"n_weights_per_dim": 10.0},
        {"observation_var": 0.0},
        {"observation_var": -1e-4},
        {"observation_var": float("nan")},
        {"stride": 0},
        {"max_segments": 0},
        {"relative": "yes"},
    ],
)
def test_bad_settings_are_refused(values: dict) -> None:
    with pytest.raises(ValueError, match="promp"):
        ProMPSettings(**values)
