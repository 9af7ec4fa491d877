"""Savitzky-Golay smoothing with the window chosen from the data (Stein's unbiased risk).

For a linear smoother ``y_hat = S y`` of data ``y = f + e`` with white noise of standard
deviation ``sigma``, Stein's unbiased risk estimate of the mean squared error is

    SURE(S) = |y - S y|^2 + 2 sigma^2 tr(S) - n sigma^2

(Stein 1981, Ann. Stat. 9:1135; for linear smoothers e.g. Hastie, Tibshirani & Friedman,
*The Elements of Statistical Learning*, 2nd ed., sec. 7.6). Among candidate Savitzky-Golay
windows (and no smoothing, whose risk is ``n sigma^2``) the one with the lowest estimate is
used: a slow movement gets a long window, a fast one a short window or none, without a
window tuned per task.

``sigma`` comes from the data too: the third differences of a smooth signal sampled fast
enough are mostly noise, and for white noise their variance is 20 sigma^2; the median
absolute deviation (/0.6745) makes the estimate robust to the movement's own share.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from exoadapt.timeseries import runs

MAD_TO_SIGMA = 1.0 / 0.6745  # for Gaussian noise
THIRD_DIFFERENCE_VARIANCE = 20.0  # var(e[t+3] - 3e[t+2] + 3e[t+1] - e[t]) / sigma^2


def noise_sigma(values: np.ndarray) -> float:
    """Robust white-noise standard deviation of ``values`` (T, ...) along axis 0, from the
    third differences pooled over every other axis (non-finite differences ignored)."""
    differences = np.diff(np.asarray(values, dtype=np.float64), n=3, axis=0)
    differences = differences[np.isfinite(differences)]
    if differences.size == 0:
        raise ValueError("need at least 4 finite samples in a row to estimate the noise")
    deviation = np.median(np.abs(differences - np.median(differences)))
    return float(deviation * MAD_TO_SIGMA / np.sqrt(THIRD_DIFFERENCE_VARIANCE))


@lru_cache(maxsize=256)
def savgol_trace(length: int, window: int, polyorder: int) -> float:
    """tr(S) of ``scipy.signal.savgol_filter`` (mode 'interp') on ``length`` samples.

    Inside, each output weighs its own sample by the window's centre coefficient; the first
    and last ``window // 2`` outputs come from one polynomial fit to the end window, whose
    hat-matrix diagonal gives their self-weights.
    """
    if window > length:
        raise ValueError(f"window {window} is longer than the {length} samples")
    from scipy.signal import savgol_coeffs  # here: scipy.signal takes ~1 s to import

    half = window // 2
    centre = float(savgol_coeffs(window, polyorder)[half])
    positions = np.arange(window, dtype=np.float64) - half
    design = np.vander(positions, polyorder + 1)
    hat = design @ np.linalg.pinv(design)
    edges = float(np.trace(hat[:half, :half]) + np.trace(hat[-half:, -half:]) if half else 0.0)
    return (length - 2 * half) * centre + edges


def sure_savgol(
    values: np.ndarray, sigma: float, windows: tuple[int, ...], polyorder: int
) -> tuple[np.ndarray, int]:
    """``values`` (T, ...) smoothed along axis 0 with the candidate window (odd, > polyorder)
    of lowest SURE, or left as they are (window 1) when smoothing does not pay. Returns
    (smoothed copy, window used)."""
    return sure_savgol_many([values], sigma, windows, polyorder)[0]


def sure_savgol_many(
    blocks: list[np.ndarray], sigma: float, windows: tuple[int, ...], polyorder: int
) -> list[tuple[np.ndarray, int]]:
    """``sure_savgol`` of each block (all of one shape (T, ...)), the window picked per
    block. The search filters all blocks together, one call per candidate window, where
    one call per block and window spent most of its time in the filter's set-up; each
    block's output is then its own call with the window picked, the very numbers
    ``sure_savgol`` alone gives (filtering together moves the edge fits' last bits)."""
    from scipy.signal import savgol_filter  # here: most importers of this module never filter

    if not blocks:
        return []
    values = np.stack([np.asarray(block, dtype=np.float64) for block in blocks], axis=-1)
    if not np.all(np.isfinite(values)):
        raise ValueError("sure_savgol needs finite values (smooth each run of them)")
    length = values.shape[0]
    size = values[..., 0].size
    variance = float(sigma) ** 2
    baseline = size * variance  # n sigma^2, also the risk of not smoothing
    originals = [np.ascontiguousarray(values[..., k]) for k in range(len(blocks))]
    best = [(baseline, 1)] * len(blocks)  # (risk, window) per block
    for window in windows:
        if window % 2 == 0 or window <= polyorder or window > length:
            continue
        smoothed = savgol_filter(values, window, polyorder, axis=0)
        trace = savgol_trace(length, window, polyorder) * (size // length)
        for k, original in enumerate(originals):
            residual = original - smoothed[..., k]
            risk = float(np.sum(residual**2)) + 2 * variance * trace - baseline
            if risk < best[k][0]:
                best[k] = (risk, window)
    return [
        (
            original.copy() if window == 1 else savgol_filter(original, window, polyorder, axis=0),
            window,
        )
        for original, (_, window) in zip(originals, best, strict=True)
    ]


def savgol_with_gaps(
    points: np.ndarray, half_window: int, polyorder: int, max_gap: int
) -> np.ndarray:
    """Savitzky-Golay on samples with holes: each frame of ``points`` (T, L, 3) is the
    value at that frame of the least-squares polynomial of degree ``polyorder`` through the
    known samples (finite in all 3 coordinates) within ``half_window`` frames each side.
    Away from holes and the ends this is the Savitzky-Golay filter (Savitzky and Golay
    1964, Anal. Chem. 36:1627); holes need no interpolation first, so a bridged frame never
    pulls on its neighbours. NaN where the window holds fewer than ``polyorder + 2``
    samples, and in a hole longer than ``max_gap`` frames or at either end."""
    points = np.asarray(points, dtype=np.float64)
    known = np.isfinite(points).all(axis=-1)  # (T, L)
    pad = ((half_window, half_window), (0, 0))
    values = np.pad(np.where(known[..., None], points, 0.0), (*pad, (0, 0)))
    windows = np.lib.stride_tricks.sliding_window_view(values, 2 * half_window + 1, axis=0)
    weights = np.lib.stride_tricks.sliding_window_view(
        np.pad(known, pad).astype(np.float64), 2 * half_window + 1, axis=0
    )  # (T, L, W)
    offsets = np.arange(-half_window, half_window + 1, dtype=np.float64)
    powers = offsets[None, :] ** np.arange(polyorder + 1)[:, None]  # (P, W)
    normal = np.einsum("tlw,pw,qw->tlpq", weights, powers, powers)
    moments = np.einsum("tlw,pw,tlcw->tlpc", weights, powers, windows)
    fits = (weights.sum(axis=-1) >= polyorder + 2) & _hole_at_most(known, max_gap)
    with np.errstate(invalid="ignore", over="ignore"):
        fits &= np.linalg.cond(normal) < 1e10  # the samples pin the polynomial down
    out = np.full(points.shape, np.nan)
    out[fits] = np.linalg.solve(normal[fits], moments[fits])[:, 0, :]
    return out


def _hole_at_most(known: np.ndarray, max_gap: int) -> np.ndarray:
    """(T, L) True where a frame is known or lies in a hole of at most ``max_gap`` frames
    with known frames on both sides."""
    out = known.copy()
    for landmark in range(known.shape[1]):
        for start, stop in runs(~known[:, landmark]):
            if start > 0 and stop < known.shape[0] and stop - start <= max_gap:
                out[start:stop, landmark] = True
    return out
