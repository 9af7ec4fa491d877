"""ProMP-conditioning baseline: forecast the elbow angle from a primitive learned on the
demonstration and conditioned on the observed window.

Method (Paraschos, Daniel, Peters & Neumann, "Probabilistic Movement Primitives", NeurIPS
2013). A ProMP describes a family of trajectories as ``y(t) = phi(t)^T w`` with normalised
radial basis functions ``phi`` on phase ``t`` in [0, 1] and Gaussian weights
``w ~ N(mu, S)``. Here the family is the demonstration itself: every stretch of
``window + max(horizons)`` consecutive samples of ``support_q`` is one short trajectory on
its own phase grid, and ``movement_primitives.promp.ProMP.imitate`` (the library's EM fit)
learns ``mu`` and ``S`` from them. A query's last ``window`` samples are observations of
the first ``window`` grid points with noise variance ``s2``; the Gaussian posterior of the
weights gives the forecast, the posterior mean trajectory at grid points
``window - 1 + h``:

    mu' = mu + S Phi_o^T (Phi_o S Phi_o^T + s2 I)^-1 (y_o - Phi_o mu)

The observation times are the same for every query, so the gain is one fixed matrix and
the whole forecast is a fixed affine map of the window, ``q_hat = c + A y_o``: one matrix
product for any number of queries. Applied one observation at a time it is what the
library's ``condition_position`` computes (the test checks this); the basis matrix comes
from the library's own RBF routine, so the model is the library's.

Level. The default fits raw angles: on a repeated movement the absolute angle carries
phase information, and on the project's synthetic trajectories raw angles forecast better
than offset ones from 10 samples ahead (at 1 sample the offset variant is better). With
``relative=True`` every segment, and every observed window, is offset by its last
observed sample, so the model predicts the change from that sample; the forecast is then
shift-equivariant, which helps when the query's level drifts away from the
demonstration's.

Basis count and noise. 10 normalised RBFs (the library's default) over the 40-sample
segments of a 20-sample window and 20-step horizon, about one per 4 samples (40 ms); 10-20
forecast about equally on the synthetic trajectories, 6-8 worse at short horizons. The
observation variance is 1e-5 rad^2: 1e-4 smooths the window enough to nearly double the
1-sample error on those trajectories, while the longer horizons barely change.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from movement_primitives.promp import ProMP
from scipy.linalg import cho_factor, cho_solve


@dataclass(frozen=True)
class ProMPSettings:
    n_weights_per_dim: int = 10  # RBFs over one segment
    observation_var: float = 1e-5  # rad^2 of each observed sample (about 0.2 degrees SD)
    stride: int = 1  # samples between successive segment starts
    max_segments: int = 200  # evenly spaced above this: the EM costs O(segments), 500 adds nothing
    relative: bool = False  # offset segments and windows by their last observed sample

    def __post_init__(self) -> None:
        counts = {
            "n_weights_per_dim": (self.n_weights_per_dim, 2),  # linspace of centres needs 2
            "stride": (self.stride, 1),
            "max_segments": (self.max_segments, 1),
        }
        for name, (value, least) in counts.items():
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ValueError(f"promp.{name} must be an integer, got {value!r}")
            if value < least:
                raise ValueError(f"promp.{name} must be at least {least}, got {value}")
        var = self.observation_var
        if isinstance(var, bool) or not isinstance(var, int | float | np.floating):
            raise ValueError(f"promp.observation_var must be a number, got {var!r}")
        if not (math.isfinite(var) and var > 0):
            raise ValueError(f"promp.observation_var must be positive and finite, got {var}")
        if not isinstance(self.relative, bool | np.bool_):
            raise ValueError(f"promp.relative must be true or false, got {self.relative!r}")


@dataclass(frozen=True, eq=False)
class ConditionedProMP:
    """A ProMP learned from one demonstration, ready to be conditioned on query windows.

    ``forecast_gain`` (H, window) and ``forecast_offset`` (H,) are the conditioned mean at
    the horizons as an affine map of the observed window, precomputed at fit time."""

    window: int
    horizons: tuple[int, ...]
    relative: bool
    observation_var: float
    n_segments: int  # segments the ProMP was learned from
    times: np.ndarray  # (window + max_h,) phase grid of one segment, 0 .. 1
    weight_mean: np.ndarray  # (n_weights,) mu
    weight_cov: np.ndarray  # (n_weights, n_weights) S
    basis: np.ndarray  # (window + max_h, n_weights) Phi, from the library's RBFs
    weight_gain: np.ndarray  # (n_weights, window) S Phi_o^T (Phi_o S Phi_o^T + s2 I)^-1
    forecast_gain: np.ndarray  # (H, window)
    forecast_offset: np.ndarray  # (H,)

    @property
    def forecast_rows(self) -> np.ndarray:
        """Grid indices of the forecast points: ``window - 1 + h``."""
        return self.window - 1 + np.asarray(self.horizons)

    def library_promp(self) -> ProMP:
        """A fresh ``movement_primitives`` ProMP holding this weight distribution."""
        promp = ProMP(n_dims=1, n_weights_per_dim=self.weight_mean.shape[0])
        return promp.from_weight_distribution(self.weight_mean.copy(), self.weight_cov.copy())

    def _centred(self, observed_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The windows as the model sees them, and the level to add back (N, 1)."""
        observed = np.asarray(observed_q, dtype=np.float64)
        if observed.ndim != 2 or observed.shape[1] != self.window:
            raise ValueError(
                f"observed_q must be (N, {self.window}) angles, got shape {observed.shape}"
            )
        if not np.all(np.isfinite(observed)):
            raise ValueError("observed_q contains non-finite values")
        level = observed[:, -1:] if self.relative else np.zeros((observed.shape[0], 1))
        return observed - level, level

    def conditioned_weight_mean(self, observed_q: np.ndarray) -> np.ndarray:
        """(N, n_weights) posterior weight means given each observed window (N, window)."""
        y, _ = self._centred(observed_q)
        residual = y - self.basis[: self.window] @ self.weight_mean
        return self.weight_mean + residual @ self.weight_gain.T

    def forecast(self, observed_q: np.ndarray) -> np.ndarray:
        """(N, len(horizons)) rad: the conditioned mean ``h`` samples after each window's
        last sample, from the observed windows (N, window) rad alone."""
        y, level = self._centred(observed_q)
        return y @ self.forecast_gain.T + self.forecast_offset + level


def segment_starts(n_samples: int, span: int, stride: int, max_segments: int) -> np.ndarray:
    """Starts of the segments of ``span`` samples cut every ``stride`` samples from a
    trajectory of ``n_samples``, thinned to at most ``max_segments`` evenly spaced ones."""
    starts = np.arange(0, n_samples - span + 1, stride)
    if len(starts) > max_segments:
        # integer floor of k (n - 1) / (m - 1): strictly increasing, so no repeats
        picks = (np.arange(max_segments) * (len(starts) - 1)) // max(max_segments - 1, 1)
        starts = starts[picks]
    return starts


def fit_promp(
    support_q: np.ndarray, window: int, horizons: Sequence[int], settings: ProMPSettings
) -> ConditionedProMP:
    """Learn a ProMP from the demonstration ``support_q`` (L,) rad and precompute its
    conditioning on a ``window``-sample observation for forecasts ``horizons`` ahead."""
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    horizons = tuple(int(h) for h in horizons)
    if not horizons or min(horizons) < 1:
        raise ValueError(f"horizons must be positive sample counts, got {horizons}")
    support = np.asarray(support_q, dtype=np.float64)
    if support.ndim != 1:
        raise ValueError(f"support_q must be one trajectory (L,), got shape {support.shape}")
    if not np.all(np.isfinite(support)):
        raise ValueError("support_q contains non-finite values")
    span = window + max(horizons)
    if len(support) < span:
        raise ValueError(
            f"support_q has {len(support)} samples, fewer than one segment of "
            f"window + max(horizons) = {span}"
        )

    starts = segment_starts(len(support), span, settings.stride, settings.max_segments)
    segments = support[starts[:, None] + np.arange(span)]  # (M, span)
    if settings.relative:
        segments = segments - segments[:, window - 1 : window]
    times = np.linspace(0.0, 1.0, span)

    promp = ProMP(n_dims=1, n_weights_per_dim=settings.n_weights_per_dim)
    promp.imitate(np.tile(times, (len(starts), 1)), segments[:, :, None])
    # the library normalises the time array in place: hand it a copy
    basis = promp._rbfs_nd_sequence(times.copy()).T  # (span, n_weights)
    mu = np.array(promp.weight_mean, dtype=np.float64)
    cov = np.array(promp.weight_cov, dtype=np.float64)
    cov = 0.5 * (cov + cov.T)  # EM output is symmetric up to rounding

    observed_basis = basis[:window]
    innovation = observed_basis @ cov @ observed_basis.T + settings.observation_var * np.eye(window)
    # K^-1 Phi_o S, transposed: the gain, without forming an inverse
    weight_gain = cho_solve(cho_factor(innovation), observed_basis @ cov).T
    forecast_basis = basis[window - 1 + np.asarray(horizons)]
    forecast_gain = forecast_basis @ weight_gain
    forecast_offset = forecast_basis @ (mu - weight_gain @ (observed_basis @ mu))

    arrays = [times, mu, cov, basis, weight_gain, forecast_gain, forecast_offset]
    for array in arrays:
        array.setflags(write=False)  # the dataclass is frozen; so are its arrays
    return ConditionedProMP(
        window=int(window),
        horizons=horizons,
        relative=bool(settings.relative),
        observation_var=float(settings.observation_var),
        n_segments=len(starts),
        times=times,
        weight_mean=mu,
        weight_cov=cov,
        basis=basis,
        weight_gain=weight_gain,
        forecast_gain=forecast_gain,
        forecast_offset=forecast_offset,
    )
