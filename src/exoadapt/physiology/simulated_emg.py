"""Simulated raw surface EMG from muscle activation (the twin's electrodes).

The signal is the amplitude-modulated Gaussian noise of Shwedyk, Balasubramanian & Scott
(1977, IEEE Trans. Biomed. Eng. 24:417, "A nonstationary model for the electromyogram"):
the amplitude follows the muscle's activation, the carrier has the sEMG power spectrum

    P(f) = f_h^4 f^2 / ((f^2 + f_l^2) (f^2 + f_h^2)^2)

(``SHWEDYK_FL_HZ``, ``SHWEDYK_FH_HZ``: a peak near 60-100 Hz and most power below 400 Hz,
as surface EMG has; De Luca 1997). On top: the electrode and amplifier noise floor (white),
and a movement artefact below 10 Hz whose size follows the elbow's speed (the cable and
skin move with the arm), which the pipeline's band-pass must remove. The amplitude is
linear in activation: brachioradialis and biceps, small mixed-fibre muscles, have a
near-linear EMG-force relation (Lawrence & De Luca 1983, J. Appl. Physiol. 54:1653).

An MVC trial is the same electrode at full activation for ``MVC_TRIAL_S``; its processed
envelope gives the MVC reference (``exoadapt.physiology.emg.mvc_from``), so a
normalised envelope of 1.0 means the MVC's level, as in a real protocol.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

SHWEDYK_FL_HZ = 60.0
SHWEDYK_FH_HZ = 120.0
MVC_TRIAL_S = 3.0
MVC_RAMP_S = 0.5
ARTEFACT_HZ = 8.0  # movement artefact: cable and skin motion, mostly below 10 Hz


@dataclass(frozen=True)
class Electrode:
    """One bipolar surface electrode's signal model (volts)."""

    rate_hz: float = 2000.0
    mvc_rms_v: float = 0.5e-3  # raw RMS at MVC: surface EMG of the arm flexors, 0.2-1 mV
    noise_rms_v: float = 3e-6  # electrode-amplifier noise floor, a few microvolts
    artefact_v_per_rad_s: float = 20e-6  # movement artefact per rad/s of elbow speed

    def __post_init__(self) -> None:
        if not self.rate_hz >= 1000.0:
            raise ValueError(f"sEMG must be sampled at 1 kHz or more, got {self.rate_hz!r} Hz")
        for name in ("mvc_rms_v", "noise_rms_v", "artefact_v_per_rad_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")


def shwedyk_carrier(samples: int, rate_hz: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Unit-RMS Gaussian noise with Shwedyk's sEMG spectrum (shaped in the frequency domain)."""
    white = np.fft.rfft(rng.standard_normal(samples))
    f = np.fft.rfftfreq(samples, 1.0 / rate_hz)
    fl, fh = SHWEDYK_FL_HZ, SHWEDYK_FH_HZ
    power = fh**4 * f**2 / ((f**2 + fl**2) * (f**2 + fh**2) ** 2)
    carrier = np.fft.irfft(white * np.sqrt(power), n=samples)
    return carrier / np.sqrt(np.mean(carrier**2))


def raw_semg(
    activation: NDArray[np.floating],
    speed_rad_s: NDArray[np.floating] | None,
    electrode: Electrode,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Raw sEMG (V) for an activation already sampled at the electrode's rate."""
    a = np.clip(np.asarray(activation, dtype=np.float64), 0.0, 1.0)
    if a.ndim != 1 or a.size < 16:
        raise ValueError(f"activation must be a 1-D series of samples, got shape {a.shape}")
    signal = electrode.mvc_rms_v * a * shwedyk_carrier(a.size, electrode.rate_hz, rng)
    signal += electrode.noise_rms_v * rng.standard_normal(a.size)
    if speed_rad_s is not None and electrode.artefact_v_per_rad_s > 0.0:
        speed = np.abs(np.asarray(speed_rad_s, dtype=np.float64))
        if speed.shape != a.shape:
            raise ValueError(f"speed {speed.shape} and activation {a.shape} differ in length")
        low = sps.butter(4, ARTEFACT_HZ, btype="lowpass", fs=electrode.rate_hz, output="sos")
        drift = sps.sosfilt(low, rng.standard_normal(a.size))
        drift /= max(float(np.sqrt(np.mean(drift**2))), 1e-12)
        signal += electrode.artefact_v_per_rad_s * speed * drift
    return signal


def mvc_trial(electrode: Electrode, rng: np.random.Generator) -> NDArray[np.float64]:
    """Raw sEMG of a maximal voluntary contraction: a ramp to full activation, then held."""
    samples = round(MVC_TRIAL_S * electrode.rate_hz)
    t = np.arange(samples) / electrode.rate_hz
    activation = np.clip(t / MVC_RAMP_S, 0.0, 1.0)
    return raw_semg(activation, None, electrode, rng)
