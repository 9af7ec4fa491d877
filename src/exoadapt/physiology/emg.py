"""Surface EMG: one processing pipeline for simulated and recorded signals.

The raw signal is band-pass filtered, full-wave rectified and low-pass filtered to a linear
envelope, which may then be normalised to a maximum voluntary contraction (MVC):

* band-pass 20-450 Hz, Butterworth, zero-phase: the sEMG band recommended by De Luca (1997,
  J. Appl. Biomech. 13:135, "The use of surface electromyography in biomechanics") and
  SENIAM (Hermens et al. 2000, J. Electromyogr. Kinesiol. 10:361); it removes movement
  artefact below 20 Hz and noise above the sEMG content;
* linear envelope: full-wave rectification, then a zero-phase Butterworth low-pass at
  about 6 Hz (Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., sec. 10.4;
  reported as recommended in Merletti's "Standards for reporting EMG data", ISEK,
  J. Electromyogr. Kinesiol.: filter type, order, cut-offs and zero-phase stated);
* MVC reference: the highest mean envelope over a 500 ms window of the MVC trial
  (Konrad 2005, "The ABC of EMG", Noraxon, ch. 6).

Filters are designed with ``scipy.signal.butter`` as second-order sections and run forward
and backward with ``scipy.signal.sosfiltfilt``: no phase lag, the magnitude response is
squared, so a stated cut-off is the -6 dB point of the whole (not the -3 dB point of one
pass). ``band_order`` and ``envelope_order`` are the order N given to ``butter``; a band-pass
of order N has 2N poles (N per edge), as in the usual "4th-order 20-450 Hz" description.

The assistance effect is the percentage reduction of the mean envelope between two
conditions, and over several units (subjects, muscles) the mean of the per-unit reductions
with a Student-t interval and the paired t-test on the envelope means.

Readers take the analog channels of a Vicon Nexus CSV export (``Devices`` block) or of a
C3D file (parsed by ezc3d in a child process: ``exoadapt.motion.readers.c3d.parse_in_child``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal as sps
from scipy import stats

from exoadapt.errors import InputError
from exoadapt.motion.readers.c3d import parse_in_child

# --- settings and results ---------------------------------------------------------------


@dataclass(frozen=True)
class EmgSettings:
    """Filter settings of the pipeline (defaults: SENIAM / De Luca 1997, see module doc)."""

    band_hz: tuple[float, float] = (20.0, 450.0)
    band_order: int = 4
    envelope_hz: float = 6.0
    envelope_order: int = 4

    def __post_init__(self) -> None:
        if len(self.band_hz) != 2:
            raise ValueError(f"band_hz must be (low, high) in Hz, got {self.band_hz!r}")
        low, high = (float(edge) for edge in self.band_hz)
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
            raise ValueError(f"band_hz must satisfy 0 < low < high, got {self.band_hz!r}")
        if not (math.isfinite(self.envelope_hz) and self.envelope_hz > 0.0):
            raise ValueError(f"envelope_hz must be a positive number, got {self.envelope_hz!r}")
        for name in ("band_order", "envelope_order"):
            order = getattr(self, name)
            if isinstance(order, bool) or not isinstance(order, int) or order < 1:
                raise ValueError(f"{name} must be a positive integer, got {order!r}")
        object.__setattr__(self, "band_hz", (low, high))
        object.__setattr__(self, "envelope_hz", float(self.envelope_hz))

    def check_rate(self, rate_hz: float) -> None:
        """Raise ValueError unless every cut-off lies below the Nyquist frequency of ``rate_hz``."""
        rate = _check_rate(rate_hz)
        nyquist = rate / 2.0
        if self.band_hz[1] >= nyquist:
            raise ValueError(
                f"band-pass upper edge {self.band_hz[1]:g} Hz is not below the Nyquist "
                f"frequency {nyquist:g} Hz of the {rate:g} Hz sampling rate: record at more "
                f"than {2 * self.band_hz[1]:g} Hz or lower the band"
            )
        if self.envelope_hz >= nyquist:
            raise ValueError(
                f"envelope cut-off {self.envelope_hz:g} Hz is not below the Nyquist "
                f"frequency {nyquist:g} Hz of the {rate:g} Hz sampling rate"
            )


DEFAULT_SETTINGS = EmgSettings()


@dataclass(frozen=True)
class EmgRecording:
    """One analog EMG channel as read from a file (values in the file's units, e.g. V)."""

    values: np.ndarray
    rate_hz: float
    channel: str
    source: str
    units: str = ""


@dataclass(frozen=True)
class PairedReduction:
    """Envelope reduction over paired units (assisted vs unassisted), in percent."""

    n: int
    reductions_percent: tuple[float, ...]
    mean_percent: float
    ci_low_percent: float
    ci_high_percent: float
    confidence: float
    assisted_means: tuple[float, ...]
    unassisted_means: tuple[float, ...]
    t_statistic: float
    p_value: float  # two-sided paired t-test of the envelope means


# --- the pipeline -----------------------------------------------------------------------


def band_pass(
    values: np.ndarray, rate_hz: float, settings: EmgSettings = DEFAULT_SETTINGS
) -> np.ndarray:
    """Zero-phase Butterworth band-pass of a raw 1-D signal."""
    x = _check_signal(values, "signal")
    settings.check_rate(rate_hz)
    sos = sps.butter(
        settings.band_order, settings.band_hz, btype="bandpass", fs=rate_hz, output="sos"
    )
    return _filtfilt(sos, x, rate_hz, settings.band_hz[0], "band-pass")


def rectify(values: np.ndarray) -> np.ndarray:
    """Full-wave rectification."""
    return np.abs(_check_signal(values, "signal"))


def linear_envelope(
    rectified: np.ndarray, rate_hz: float, settings: EmgSettings = DEFAULT_SETTINGS
) -> np.ndarray:
    """Zero-phase Butterworth low-pass of a rectified signal, clipped at zero."""
    x = _check_signal(rectified, "rectified signal")
    settings.check_rate(rate_hz)
    sos = sps.butter(
        settings.envelope_order, settings.envelope_hz, btype="lowpass", fs=rate_hz, output="sos"
    )
    envelope = _filtfilt(sos, x, rate_hz, settings.envelope_hz, "envelope low-pass")
    # A Butterworth low-pass rings (undershoots) after a sharp burst; an amplitude is >= 0.
    return np.maximum(envelope, 0.0)


def process(
    values: np.ndarray, rate_hz: float, settings: EmgSettings = DEFAULT_SETTINGS
) -> np.ndarray:
    """Linear envelope of a raw sEMG signal: band-pass, full-wave rectify, low-pass."""
    x = _check_signal(values, "signal")
    settings.check_rate(rate_hz)
    return linear_envelope(rectify(band_pass(x, rate_hz, settings)), rate_hz, settings)


def envelope_mean(envelope: np.ndarray) -> float:
    """Mean amplitude of an envelope (or of a 0-d level)."""
    return float(np.mean(_check_level(envelope, "envelope")))


def rms(values: np.ndarray) -> float:
    """Root mean square of a signal."""
    x = _check_signal(values, "signal")
    return float(np.sqrt(np.mean(x * x)))


def mvc_from(envelope: np.ndarray, rate_hz: float, window_s: float = 0.5) -> float:
    """MVC reference: the peak of the envelope's moving mean over ``window_s`` (Konrad 2005)."""
    x = _check_signal(envelope, "MVC envelope")
    rate = _check_rate(rate_hz)
    if not (math.isfinite(window_s) and window_s > 0.0):
        raise ValueError(f"window_s must be a positive number, got {window_s!r}")
    width = max(1, round(window_s * rate))
    if width > x.size:
        raise ValueError(
            f"MVC envelope has {x.size} samples ({x.size / rate:.3g} s), shorter than the "
            f"{window_s:g} s window ({width} samples at {rate:g} Hz)"
        )
    sums = np.cumsum(np.concatenate(([0.0], x)))
    peak = float(np.max((sums[width:] - sums[:-width]) / width))
    if peak <= 0.0:
        raise ValueError("MVC envelope is zero everywhere: no contraction to normalise to")
    return peak


def normalise_to_mvc(envelope: np.ndarray, mvc_value: float) -> np.ndarray:
    """Envelope as a fraction of the MVC reference (1.0 = MVC; x100 for %MVC)."""
    x = _check_signal(envelope, "envelope")
    mvc = float(mvc_value)
    if not (math.isfinite(mvc) and mvc > 0.0):
        raise ValueError(f"MVC value must be a positive finite number, got {mvc_value!r}")
    return x / mvc


# --- the assistance effect --------------------------------------------------------------


def percent_reduction(assisted: np.ndarray, unassisted: np.ndarray) -> float:
    """``100 * (1 - mean(assisted) / mean(unassisted))`` of two envelopes (or levels)."""
    a = envelope_mean(assisted)
    u = envelope_mean(unassisted)
    if u <= 0.0:
        raise ValueError(f"unassisted mean envelope must be positive, got {u:g}")
    return 100.0 * (1.0 - a / u)


def paired_reduction(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]], confidence: float = 0.95
) -> PairedReduction:
    """Mean per-unit reduction with a Student-t interval, and the paired t-test p-value.

    ``pairs`` holds one ``(assisted, unassisted)`` pair of envelopes (or mean levels) per
    unit, e.g. per subject. The interval is ``mean +- t_{(1+c)/2, n-1} s / sqrt(n)`` of the
    per-unit reductions; the test compares the envelope means (``scipy.stats.ttest_rel``).
    """
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    pairs = list(pairs)
    if len(pairs) < 2:
        raise ValueError(f"a paired interval needs at least 2 pairs, got {len(pairs)}")
    assisted, unassisted, reductions = [], [], []
    for index, pair in enumerate(pairs):
        if len(pair) != 2:
            raise ValueError(
                f"pair {index}: expected (assisted, unassisted), got {len(pair)} items"
            )
        try:
            reductions.append(percent_reduction(pair[0], pair[1]))
        except ValueError as error:
            raise ValueError(f"pair {index}: {error}") from None
        assisted.append(envelope_mean(pair[0]))
        unassisted.append(envelope_mean(pair[1]))
    r = np.asarray(reductions)
    n = r.size
    mean = float(np.mean(r))
    half = float(stats.t.ppf((1.0 + confidence) / 2.0, n - 1) * np.std(r, ddof=1) / np.sqrt(n))
    test = stats.ttest_rel(assisted, unassisted)
    return PairedReduction(
        n=n,
        reductions_percent=tuple(float(v) for v in r),
        mean_percent=mean,
        ci_low_percent=mean - half,
        ci_high_percent=mean + half,
        confidence=float(confidence),
        assisted_means=tuple(assisted),
        unassisted_means=tuple(unassisted),
        t_statistic=float(test.statistic),
        p_value=float(test.pvalue),
    )


# --- readers ----------------------------------------------------------------------------


def read_emg_csv(path: str | Path, channel: str) -> EmgRecording:
    """One channel of the ``Devices`` block of a Vicon Nexus CSV export.

    Layout: ``Devices``; the rate in Hz; device names; column labels (``Frame``, ``Sub
    Frame``, ``EMG1``..); units; then one row per sample until a blank row or the end.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            rows = _devices_rows(csv.reader(handle), path)
    except FileNotFoundError:
        raise InputError(path, "file not found", channel) from None
    except IsADirectoryError:
        raise InputError(path, "is a directory, not a CSV file", channel) from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise InputError(path, f"not a readable CSV file ({error})", channel) from None
    rate, labels, units, data = rows
    column = _find_channel([label.strip() for label in labels], channel, path)
    values = np.empty(len(data))
    for index, row in enumerate(data):
        cell = row[column].strip() if column < len(row) else ""
        try:
            values[index] = float(cell) if cell else np.nan
        except ValueError:
            raise InputError(
                path, f"line {index + 6}: {cell!r} is not a number", labels[column]
            ) from None
    _require_finite(values, path, labels[column], "line", first=6)
    if values.size < 2:
        raise InputError(path, f"only {values.size} samples", labels[column])
    unit = units[column].strip() if column < len(units) else ""
    return EmgRecording(values, rate, labels[column].strip(), str(path), unit)


def read_emg_c3d(path: str | Path, channel: str) -> EmgRecording:
    """One analog channel of a C3D file, matched by its label (``Biceps.EMG4``), the part
    after the dot (``EMG4``) or the part before it (``Biceps``); values as ezc3d scales them."""
    path = Path(path)
    _check_c3d_header(path, channel)
    arrays = parse_in_child(path, _CHILD, channel)
    labels = [str(label).strip() for label in arrays.get("labels", np.array([])).ravel()]
    analogs = np.asarray(arrays.get("analogs", np.empty((0, 0))), dtype=np.float64)
    if analogs.ndim != 2 or analogs.shape[0] == 0 or not labels:
        raise InputError(path, "the file holds no analog channels", channel)
    if len(labels) != analogs.shape[0]:
        raise InputError(
            path,
            f"{len(labels)} analog labels for {analogs.shape[0]} channels",
            "ANALOG:LABELS",
        )
    index = _find_channel(labels, channel, path)
    rate_values = np.ravel(arrays.get("rate", np.array([])))
    rate = float(rate_values[0]) if rate_values.size else float("nan")
    if not (math.isfinite(rate) and rate > 0.0):
        raise InputError(path, f"analog rate must be positive, got {rate:g}", "ANALOG:RATE")
    units_values = [str(unit).strip() for unit in np.ravel(arrays.get("units", np.array([])))]
    unit = units_values[index] if index < len(units_values) else ""
    values = analogs[index].copy()
    _require_finite(values, path, labels[index], "sample", first=0)
    if values.size < 2:
        raise InputError(path, f"only {values.size} samples", labels[index])
    return EmgRecording(values, rate, labels[index], str(path), unit)


# --- checks -----------------------------------------------------------------------------


def _check_rate(rate_hz: float) -> float:
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise ValueError(f"sampling rate must be a number in Hz, got {rate_hz!r}") from None
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"sampling rate must be a positive number of Hz, got {rate_hz!r}")
    return rate


def _check_signal(values: np.ndarray, what: str) -> np.ndarray:
    x = np.asarray(values)
    if x.ndim != 1:
        raise ValueError(f"{what} must be 1-D (samples,), got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{what} is empty")
    if x.dtype.kind not in "fiu":
        raise ValueError(f"{what} must hold real numbers, got dtype {x.dtype}")
    x = x.astype(np.float64, copy=False)
    runs = _nonfinite_runs(x)
    if runs:
        raise ValueError(f"{what} has non-finite samples (NaN/inf) at {_runs_text(runs)}")
    return x


def _check_level(values: np.ndarray, what: str) -> np.ndarray:
    x = np.asarray(values)
    return _check_signal(np.atleast_1d(x) if x.ndim == 0 else x, what)


def _nonfinite_runs(x: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) index of each run of non-finite samples."""
    bad = ~np.isfinite(x)
    if not bad.any():
        return []
    edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _runs_text(runs: list[tuple[int, int]], first: int = 0, noun: str = "sample") -> str:
    shown = ", ".join(
        f"{noun} {a + first}" if a == b else f"{noun}s {a + first}-{b + first}" for a, b in runs[:3]
    )
    more = f" and {len(runs) - 3} more runs" if len(runs) > 3 else ""
    return shown + more


def _require_finite(values: np.ndarray, path: Path, channel: str, noun: str, first: int) -> None:
    runs = _nonfinite_runs(values)
    if runs:
        raise InputError(
            path, f"missing or non-finite values at {_runs_text(runs, first, noun)}", channel
        )


def _filtfilt(sos: np.ndarray, x: np.ndarray, rate_hz: float, cutoff_hz: float, name: str):
    # scipy's default padlen (a few samples) hides the edge transient of a low cut-off;
    # padding by one period of the cut-off keeps it off the ends of the record.
    padlen = max(_default_padlen(sos), math.ceil(rate_hz / cutoff_hz))
    if x.size <= padlen:
        raise ValueError(
            f"signal too short for the {name} filter: {x.size} samples, it needs more than "
            f"{padlen} (padlen: one period of {cutoff_hz:g} Hz at {rate_hz:g} Hz)"
        )
    return sps.sosfiltfilt(sos, x, padlen=padlen)


def _default_padlen(sos: np.ndarray) -> int:
    """``scipy.signal.sosfiltfilt``'s default padlen for ``sos``."""
    zeros = min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    return 3 * (2 * len(sos) + 1 - zeros)


def _find_channel(labels: list[str], channel: str, path: Path) -> int:
    wanted = str(channel).strip().casefold()
    exact = [i for i, label in enumerate(labels) if label.casefold() == wanted]
    if len(exact) == 1:
        return exact[0]
    parts = [
        i
        for i, label in enumerate(labels)
        if "." in label and wanted in (p.strip().casefold() for p in label.rsplit(".", 1))
    ]
    if len(exact) > 1 or len(parts) > 1:
        found = ", ".join(labels[i] for i in (exact or parts))
        raise InputError(path, f"channel name is ambiguous: it matches {found}", channel)
    if parts:
        return parts[0]
    named = [label for label in labels if label]
    listed = ", ".join(named[:20]) + (f", ... ({len(named)} in all)" if len(named) > 20 else "")
    raise InputError(path, f"no such channel; the file has {listed}", channel)


def _devices_rows(reader, path: Path) -> tuple[float, list[str], list[str], list[list[str]]]:
    head = [next(reader, None) for _ in range(5)]
    if head[0] is None or not head[0] or head[0][0].strip() != "Devices":
        raise InputError(
            path, "not a Vicon Nexus CSV export: the first line should be 'Devices'", "Devices"
        )
    if any(row is None for row in head):
        raise InputError(path, "the Devices block ends before its header rows", "Devices")
    try:
        rate = float(head[1][0])
    except (IndexError, ValueError):
        cell = head[1][0] if head[1] else ""
        raise InputError(path, f"line 2: rate {cell!r} is not a number", "Devices") from None
    if not (math.isfinite(rate) and rate > 0.0):
        raise InputError(path, f"line 2: rate must be positive, got {rate:g}", "Devices")
    data = []
    for row in reader:
        if not any(cell.strip() for cell in row):
            break  # a blank row ends the block (a Trajectories block may follow)
        data.append(row)
    return rate, head[3], head[4], data


def _check_c3d_header(path: Path, channel: str) -> None:
    try:
        with open(path, "rb") as handle:
            header = handle.read(512)
    except FileNotFoundError:
        raise InputError(path, "file not found", channel) from None
    except IsADirectoryError:
        raise InputError(path, "is a directory, not a C3D file", channel) from None
    if len(header) < 512:
        raise InputError(path, f"not a C3D file: {len(header)} bytes, short of a header", channel)
    if header[1] != 0x50 or header[0] < 2:
        raise InputError(path, "not a C3D file (its first block is no C3D header)", channel)


# Run in a child process (``python -P -c``), since ezc3d can crash or hang on a corrupt
# file: writes the ANALOG labels, rate, units and data to the .npz argv[2], errors to
# stderr with exit status 3.
_CHILD = """
import sys
import numpy as np
try:
    import ezc3d
    c3d = ezc3d.c3d(sys.argv[1])
    analog = c3d["parameters"].get("ANALOG", {})
    def value(name):
        entry = analog.get(name)
        return entry.get("value") if hasattr(entry, "get") else None
    labels = []
    for name in ["LABELS"] + [f"LABELS{i}" for i in range(2, 10)]:
        labels += [str(label) for label in (value(name) or [])]
    units = []
    for name in ["UNITS"] + [f"UNITS{i}" for i in range(2, 10)]:
        units += [str(unit) for unit in (value(name) or [])]
    data = np.asarray(c3d["data"]["analogs"], dtype=np.float64)
    rate = value("RATE")
    if rate is None:
        rate = [c3d["header"].get("analogs", {}).get("frame_rate", float("nan"))]
    np.savez(
        sys.argv[2],
        analogs=data.reshape(data.shape[-2], data.shape[-1]) if data.size else np.empty((0, 0)),
        labels=np.array(labels, dtype=str),
        units=np.array(units, dtype=str),
        rate=np.asarray(rate, dtype=np.float64).ravel(),
    )
except Exception as error:
    sys.stderr.write(f"{type(error).__name__}: {error}")
    sys.exit(3)
"""
