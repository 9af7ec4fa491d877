"""sEMG pipeline: the real pyomeca box lift (biceps), a synthetic signal of known envelope,
paired reduction statistics against hand computation, and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from exoadapt.errors import InputError
from exoadapt.paths import RESOURCES_DIR
from exoadapt.physiology import emg
from exoadapt.physiology.emg import EmgSettings

BOX_LIFT = RESOURCES_DIR / "emg_mocap_pyomeca_boxlift"
CSV = BOX_LIFT / "analogs.csv"
C3D = BOX_LIFT / "markers_analogs.c3d"
RATE = 2000.0


# --- the real recording -----------------------------------------------------------------


@pytest.fixture(scope="module")
def biceps():
    return emg.read_emg_csv(CSV, "EMG4"), emg.read_emg_c3d(C3D, "EMG4")


def test_csv_and_c3d_hold_the_same_biceps_samples(biceps):
    from_csv, from_c3d = biceps
    assert from_csv.channel == "EMG4"
    assert from_c3d.channel == "Biceps.EMG4"
    assert from_csv.rate_hz == from_c3d.rate_hz == RATE
    assert from_csv.units == from_c3d.units == "V"
    assert from_csv.values.shape == from_c3d.values.shape == (11600,)  # 580 frames x 20
    # The CSV keeps 3 significant digits: at most half a unit in the last one.
    np.testing.assert_allclose(from_csv.values, from_c3d.values, rtol=5.1e-3, atol=1e-12)
    # C3D labels are not in CSV column order: the match is by name, not by position.
    triceps = emg.read_emg_c3d(C3D, "Triceps")
    assert triceps.channel == "Triceps.EMG5"
    assert not np.allclose(triceps.values, from_c3d.values)


def test_box_lift_biceps_envelope(biceps):
    from_csv, from_c3d = biceps
    settings = EmgSettings()
    envelope = emg.process(from_c3d.values, from_c3d.rate_hz, settings)
    from_csv_envelope = emg.process(from_csv.values, from_csv.rate_hz, settings)
    assert envelope.shape == from_c3d.values.shape
    assert np.max(np.abs(envelope - from_csv_envelope)) < 1e-3 * envelope.max()
    assert envelope.min() >= 0.0
    # Smooth: almost no power (around the mean) above twice the envelope cut-off.
    spectrum = np.abs(np.fft.rfft(envelope - envelope.mean())) ** 2
    frequency = np.fft.rfftfreq(envelope.size, 1.0 / from_c3d.rate_hz)
    assert spectrum[frequency > 2 * settings.envelope_hz].sum() < 1e-4 * spectrum.sum()
    # Bursts of activity well above the quiet baseline during the lift.
    quiet, active = np.percentile(envelope, [10, 95])
    assert active > 10 * quiet
    # Biceps sEMG envelope of a lift: tens to hundreds of microvolts.
    assert 2e-5 < envelope.max() < 2e-3


# --- a synthetic signal with a known envelope -------------------------------------------


def _activation(t: np.ndarray) -> np.ndarray:
    """Raised-cosine bursts of 1.2 s, peaks 1.0 / 0.6 / 0.8, quiet in between."""
    a = np.zeros_like(t)
    for start, peak in ((0.8, 1.0), (3.0, 0.6), (5.2, 0.8)):
        inside = (t >= start) & (t < start + 1.2)
        a[inside] = peak * 0.5 * (1.0 - np.cos(2.0 * np.pi * (t[inside] - start) / 1.2))
    return a


def _semg(activation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Activation-modulated Gaussian noise band-limited to 30-300 Hz, plus a small floor."""
    carrier_sos = sps.butter(4, (30.0, 300.0), btype="bandpass", fs=RATE, output="sos")
    carrier = sps.sosfilt(carrier_sos, rng.standard_normal(activation.size + 4000))[4000:]
    carrier /= carrier.std()
    return 1e-4 * (activation * carrier + 0.005 * rng.standard_normal(activation.size))


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(20240611)
    t = np.arange(0.0, 8.0, 1.0 / RATE)
    activation = _activation(t)
    mvc_trial = _semg(np.ones(round(3 * RATE)), rng)  # 3 s at full activation
    mvc = emg.mvc_from(emg.process(mvc_trial, RATE), RATE, window_s=0.5)
    return t, activation, mvc, rng


def test_recovered_envelope_follows_the_known_activation(synthetic):
    _, activation, mvc, rng = synthetic
    normalised = emg.normalise_to_mvc(emg.process(_semg(activation, rng), RATE), mvc)
    r = np.corrcoef(normalised, activation)[0, 1]
    assert r > 0.95, r
    # MVC-normalised, the envelope is the activation itself (1.0 = the MVC trial); the MVC,
    # a peak over noisy windows, runs a few percent high, so the levels a few percent low.
    assert 0.85 < normalised.mean() / activation.mean() < 1.05
    assert np.sqrt(np.mean((normalised - activation) ** 2)) < 0.06
    # Same shape once scaled onto each other (least squares), and quiet between bursts.
    scale = normalised @ activation / (activation @ activation)
    shape_error = np.linalg.norm(normalised - scale * activation) / np.linalg.norm(
        scale * activation
    )
    assert shape_error < 0.15, shape_error
    assert normalised[activation == 0.0].max() < 0.05


def test_known_reduction_is_recovered(synthetic):
    _, activation, _, rng = synthetic
    unassisted = emg.process(_semg(activation, rng), RATE)
    assisted = emg.process(_semg(0.7 * activation, rng), RATE)
    reduction = emg.percent_reduction(assisted, unassisted)
    assert reduction == pytest.approx(30.0, abs=3.0)
    assert emg.percent_reduction(unassisted, unassisted) == 0.0


def test_mvc_is_the_peak_of_the_moving_mean():
    envelope = np.concatenate([np.zeros(100), np.full(50, 2.0), np.full(50, 4.0), np.zeros(100)])
    # 100-sample windows (0.5 s at 200 Hz): best is the 50 x 2 + 50 x 4 stretch.
    assert emg.mvc_from(envelope, 200.0, window_s=0.5) == pytest.approx(3.0)
    assert emg.mvc_from(envelope, 200.0, window_s=0.25) == pytest.approx(4.0)
    np.testing.assert_allclose(emg.normalise_to_mvc(envelope, 4.0).max(), 1.0)


# --- paired statistics ------------------------------------------------------------------


def test_paired_reduction_matches_hand_computation():
    # Per-unit levels (assisted, unassisted); reductions 20, 30, 40, 30 percent.
    pairs = [(8.0, 10.0), (14.0, 20.0), (3.0, 5.0), (np.full(7, 7.0), np.full(9, 10.0))]
    result = emg.paired_reduction(pairs, confidence=0.95)
    assert result.n == 4
    np.testing.assert_allclose(result.reductions_percent, [20.0, 30.0, 40.0, 30.0])
    assert result.mean_percent == pytest.approx(30.0)
    # s = sqrt(200 / 3) = 8.16497; t(0.975, 3) = 3.182446; half width = 3.182446 * s / 2.
    half = 3.182446305 * np.sqrt(200.0 / 3.0) / 2.0
    assert half == pytest.approx(12.99228, abs=1e-4)
    assert result.ci_low_percent == pytest.approx(30.0 - half, abs=1e-6)
    assert result.ci_high_percent == pytest.approx(30.0 + half, abs=1e-6)
    # Paired t on the means: differences -2, -6, -2, -3 -> mean -3.25, s = 1.892969.
    d = np.array([-2.0, -6.0, -2.0, -3.0])
    t_hand = d.mean() / (d.std(ddof=1) / 2.0)
    assert result.t_statistic == pytest.approx(t_hand)
    assert result.t_statistic == pytest.approx(-3.43375, abs=1e-4)
    assert 0.01 < result.p_value < 0.05  # two-sided, 3 degrees of freedom
    narrower = emg.paired_reduction(pairs, confidence=0.5)
    assert narrower.ci_high_percent - narrower.ci_low_percent < 2 * half


def test_paired_reduction_rejects_too_few_pairs():
    with pytest.raises(ValueError, match="at least 2 pairs"):
        emg.paired_reduction([(1.0, 2.0)])
    with pytest.raises(ValueError, match="pair 1: unassisted mean envelope must be positive"):
        emg.paired_reduction([(1.0, 2.0), (1.0, 0.0)])


# --- bad inputs -------------------------------------------------------------------------


def test_nan_run_is_located():
    x = np.random.default_rng(0).standard_normal(4000)
    x[1200:1250] = np.nan
    x[3000] = np.inf
    with pytest.raises(ValueError, match=r"non-finite .* samples 1200-1249, sample 3000"):
        emg.process(x, RATE)


def test_too_short_for_the_filter():
    with pytest.raises(ValueError, match=r"too short for the band-pass filter: 50 samples"):
        emg.process(np.ones(50), RATE)
    # Long enough for the band-pass (100 samples) but not for one 6 Hz period (334).
    with pytest.raises(ValueError, match=r"too short for the envelope low-pass filter: 300"):
        emg.process(np.random.default_rng(1).standard_normal(300), RATE)


def test_rate_too_low_for_the_band():
    with pytest.raises(ValueError, match=r"450 Hz .* Nyquist frequency 250 Hz of the 500 Hz"):
        emg.process(np.zeros(5000), 500.0)


@pytest.mark.parametrize("rate", [0.0, -2000.0, float("nan")])
def test_non_positive_rate(rate):
    with pytest.raises(ValueError, match="sampling rate must be a positive"):
        emg.process(np.zeros(5000), rate)


def test_wrong_shapes_and_settings():
    with pytest.raises(ValueError, match=r"must be 1-D .* shape \(2, 5000\)"):
        emg.process(np.zeros((2, 5000)), RATE)
    with pytest.raises(ValueError, match="empty"):
        emg.percent_reduction(np.array([]), np.ones(3))
    with pytest.raises(ValueError, match="0 < low < high"):
        EmgSettings(band_hz=(450.0, 20.0))
    with pytest.raises(ValueError, match="band_order must be a positive integer"):
        EmgSettings(band_order=0)
    with pytest.raises(ValueError, match=r"shorter than the 0\.5 s window"):
        emg.mvc_from(np.ones(10), RATE)
    with pytest.raises(ValueError, match="MVC value must be a positive"):
        emg.normalise_to_mvc(np.ones(10), 0.0)


@pytest.mark.parametrize("read, path", [(emg.read_emg_csv, CSV), (emg.read_emg_c3d, C3D)])
def test_unknown_channel_names_file_and_channel(read, path):
    with pytest.raises(InputError, match=r"EMG99: no such channel; the file has .*EMG4") as caught:
        read(path, "EMG99")
    assert caught.value.source == str(path)
    assert caught.value.key == "EMG99"


def test_garbage_files_name_the_file(tmp_path):
    garbage = tmp_path / "garbage.c3d"
    garbage.write_bytes(b"this is not a c3d file\n" * 40)
    with pytest.raises(InputError, match=r"garbage\.c3d: EMG4: not a C3D file"):
        emg.read_emg_c3d(garbage, "EMG4")
    text = tmp_path / "garbage.csv"
    text.write_text("hello,world\n1,2\n")
    with pytest.raises(InputError, match=r"garbage\.csv: Devices: not a Vicon Nexus CSV"):
        emg.read_emg_csv(text, "EMG4")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(InputError, match=r"binary\.csv"):
        emg.read_emg_csv(binary, "EMG4")
    with pytest.raises(InputError, match=r"missing\.csv: EMG4: file not found"):
        emg.read_emg_csv(tmp_path / "missing.csv", "EMG4")


def test_csv_with_a_gap_and_text_names_the_lines(tmp_path):
    lines = CSV.read_text().splitlines()[:200]
    header = lines[3].split(",")
    column = header.index("EMG4")

    def with_cell(number: int, text: str) -> list[str]:
        cells = lines[number - 1].split(",")
        cells[column] = text
        return [*lines[: number - 1], ",".join(cells), *lines[number:]]

    gap = tmp_path / "gap.csv"
    edited = with_cell(20, "")
    edited = [*edited[:20], *with_cell(21, "")[20:]]
    gap.write_text("\n".join(edited) + "\n")
    with pytest.raises(InputError, match=r"gap\.csv: EMG4: missing .* lines 20-21"):
        emg.read_emg_csv(gap, "EMG4")
    text = tmp_path / "text.csv"
    text.write_text("\n".join(with_cell(30, "oops")) + "\n")
    with pytest.raises(InputError, match=r"text\.csv: EMG4: line 30: 'oops' is not a number"):
        emg.read_emg_csv(text, "EMG4")
