"""MyoArm's elbow muscles, static optimisation, the Umberger 2003 energy model, simulated
sEMG, and a unit's physiology (known reductions recovered end to end)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import signal as sps

from exoadapt.physiology import emg
from exoadapt.physiology.energy import (
    MIN_HEAT_W_KG,
    muscle_mass_kg,
    umberger_2003,
)
from exoadapt.physiology.myoarm import ELBOW_MUSCLES, elbow_muscles, static_optimisation
from exoadapt.physiology.simulated_emg import (
    Electrode,
    mvc_trial,
    raw_semg,
    shwedyk_carrier,
)

FLEXORS = ("BRD", "BIClong", "BICshort", "BRA", "PT")
EXTENSORS = ("TRIlong", "TRIlat", "TRImed", "ANC")


@pytest.fixture(scope="module")
def muscles():
    return elbow_muscles()


# --- MyoArm ------------------------------------------------------------------------------


def test_elbow_muscles_have_the_expected_actions(muscles):
    assert muscles.names == ELBOW_MUSCLES
    assert muscles.angle_rad[0] == 0.0 and muscles.angle_rad[-1] == pytest.approx(2.269, abs=1e-3)
    middle = muscles.at(np.array([1.3]), np.array([0.0]))
    arms = dict(zip(muscles.names, middle.moment_arm_m[0], strict=True))
    assert all(arms[name] > 0 for name in FLEXORS), arms
    assert all(arms[name] < 0 for name in EXTENSORS), arms
    # The brachioradialis has the largest flexion moment arm (DESIGN: "MyoArm").
    assert max(FLEXORS, key=arms.get) == "BRD"
    assert 0.03 < arms["BRD"] < 0.1
    capacity = middle.torque_capacity_nm[0]
    assert 30 < capacity[capacity > 0].sum() < 150  # N m of flexion at full activation
    # Shortening lowers a muscle's force, lengthening raises it (force-velocity).
    brd = muscles.index("BRD")
    forces = muscles.at(np.full(3, 1.3), np.array([3.0, 0.0, -3.0])).active_force_n[:, brd]
    assert forces[0] < forces[1] < forces[2]
    assert np.all((muscles.force_length >= 0) & (muscles.force_length <= 1.0 + 1e-9))


def test_interpolation_meets_the_grid_and_clips_outside(muscles):
    q = muscles.angle_rad[[3, 10]]
    v = muscles.velocity_rad_s[[5, 16]]
    point = muscles.at(q, v)
    assert np.allclose(point.active_force_n[0], muscles.active_force_n[3, 5])
    assert np.allclose(point.moment_arm_m[1], muscles.moment_arm_m[10])
    beyond = muscles.at(np.array([3.0, -1.0]), np.array([50.0, -50.0]))
    assert np.allclose(beyond.moment_arm_m[0], muscles.moment_arm_m[-1])
    assert np.allclose(beyond.active_force_n[1], muscles.active_force_n[0, 0])


# --- static optimisation -----------------------------------------------------------------


def test_static_optimisation_meets_the_torque_at_least_cost(muscles):
    rng = np.random.default_rng(3)
    q = rng.uniform(0.2, 2.1, 6)
    dq = rng.uniform(-2, 2, 6)
    tau = np.array([5.0, 20.0, -8.0, 0.0, 15.0, -15.0])
    point = muscles.at(q, dq)
    c = point.torque_capacity_nm
    result = static_optimisation(tau, c)
    a = result.activation
    assert np.all((a >= 0) & (a <= 1))
    assert np.allclose(result.muscle_torque_nm + result.reserve_nm, tau, atol=1e-9)
    assert np.all(np.abs(result.reserve_nm) < 0.03 * np.abs(tau) + 1e-9)  # within capacity
    # Only the muscles that help: flexors for a flexion torque, extensors for extension.
    assert np.all(a[tau > 0][:, c[tau > 0][0] < 0] == 0)
    assert np.all(a[3] == 0)
    # Optimal: the Karush-Kuhn-Tucker conditions of the convex problem hold with one
    # multiplier per sample, lambda = 2 reserve (reserve_nm = 1): a free muscle sits at
    # lambda c / 2, a saturated one has lambda c / 2 >= 1, an idle one lambda c <= 0.
    lam = 2.0 * result.reserve_nm[:, None]
    free = (a > 1e-9) & (a < 1 - 1e-9)
    assert np.allclose(a[free], (lam * c / 2)[free], atol=1e-6)
    assert np.all((lam * c / 2)[a >= 1 - 1e-9] >= 1 - 1e-6)
    assert np.all((lam * c)[a <= 1e-9] <= 1e-6)


def test_beyond_capacity_the_reserve_takes_the_rest(muscles):
    point = muscles.at(np.array([1.3]), np.array([0.0]))
    c = point.torque_capacity_nm
    capacity = c[c > 0].sum()
    result = static_optimisation(np.array([capacity + 40.0]), c)
    flexors = c[0] > 0
    assert np.all(result.activation[0, flexors] > 0.99)
    assert result.reserve_nm[0] == pytest.approx(40.0, abs=1.0)


def test_static_optimisation_rejects_bad_input():
    with pytest.raises(ValueError, match="do not match"):
        static_optimisation(np.zeros(3), np.ones((2, 4)))
    with pytest.raises(ValueError, match="finite"):
        static_optimisation(np.array([np.nan]), np.ones((1, 4)))


# --- Umberger 2003 -----------------------------------------------------------------------


def test_energy_model_matches_the_paper_in_its_simple_cases():
    mass = np.array([1.0])
    at = {
        "fibre_length": np.array([1.0]),
        "fibre_velocity_l0_s": np.array([0.0]),
        "force_length": np.array([1.0]),
        "fibre_force_n": np.array([0.0]),
        "fibre_velocity_m_s": np.array([0.0]),
        "mass_kg": mass,
    }
    heat, work = umberger_2003(activation=np.array([1.0]), **at, fast_twitch_percent=50.0)
    # Isometric, full activation, optimal length: (1.28 * 50 + 25) * 1.5 W/kg.
    assert heat[0] == pytest.approx((1.28 * 50 + 25) * 1.5) and work[0] == 0.0
    heat, _ = umberger_2003(activation=np.array([0.0]), **at)
    assert heat[0] == pytest.approx(MIN_HEAT_W_KG)  # the floor
    shortening = dict(at, fibre_velocity_l0_s=np.array([-1.0]), fibre_velocity_m_s=np.array([-0.1]))
    shortening["fibre_force_n"] = np.array([100.0])
    heat_s, work_s = umberger_2003(activation=np.array([1.0]), **shortening)
    assert heat_s[0] > heat[0] and work_s[0] == pytest.approx(10.0)  # F v = 100 N x 0.1 m/s
    lengthening = dict(shortening, fibre_velocity_l0_s=np.array([1.0]))
    lengthening["fibre_velocity_m_s"] = np.array([0.1])
    _, work_l = umberger_2003(activation=np.array([1.0]), **lengthening)
    assert work_l[0] == pytest.approx(-10.0)  # negative work: the muscle is stretched
    levels = [umberger_2003(activation=np.array([a]), **at)[0][0] for a in (0.1, 0.3, 0.6, 0.9)]
    assert np.all(np.diff(levels) > 0)


def test_muscle_mass_from_cross_section():
    # 250 N at 0.25 MPa is 10 cm^2; times 0.1 m and 1059.7 kg/m^3.
    assert muscle_mass_kg(np.array([250.0]), np.array([0.1]))[0] == pytest.approx(0.10597)


# --- simulated sEMG ----------------------------------------------------------------------


def test_carrier_has_the_semg_spectrum():
    rng = np.random.default_rng(5)
    carrier = shwedyk_carrier(20000, 2000.0, rng)
    assert np.sqrt(np.mean(carrier**2)) == pytest.approx(1.0)
    f, power = sps.welch(carrier, fs=2000.0, nperseg=1024)
    cumulative = np.cumsum(power) / np.sum(power)
    median = f[np.searchsorted(cumulative, 0.5)]
    assert 50.0 < median < 130.0, median  # surface EMG's median frequency
    assert cumulative[np.searchsorted(f, 450.0)] > 0.95  # little beyond the band-pass


def test_simulated_semg_recovers_the_activation_through_the_pipeline():
    electrode = Electrode()
    rate = electrode.rate_hz
    t = np.arange(0.0, 6.0, 1.0 / rate)
    activation = 0.05 + 0.6 * (1 - np.cos(2 * np.pi * 0.5 * t)) / 2
    speed = np.abs(2.0 * np.sin(2 * np.pi * 0.5 * t))
    mvc = emg.mvc_from(emg.process(mvc_trial(electrode, np.random.default_rng(1)), rate), rate)
    raw = raw_semg(activation, speed, electrode, np.random.default_rng(2))
    envelope = emg.normalise_to_mvc(emg.process(raw, rate), mvc)
    inner = slice(int(0.5 * rate), int(5.5 * rate))  # away from the filters' edges
    assert np.corrcoef(envelope[inner], activation[inner])[0, 1] > 0.95
    # The MVC, a peak over noisy 500 ms windows, runs a little high, the levels a little low.
    assert 0.85 < envelope[inner].mean() / activation[inner].mean() < 1.05
    # The movement artefact lies below the band: at rest the envelope is the noise floor.
    quiet = raw_semg(np.zeros_like(t), 4.0 * np.ones_like(t), electrode, np.random.default_rng(3))
    unfiltered = emg.linear_envelope(np.abs(quiet), rate)
    filtered = emg.process(quiet, rate)
    assert filtered[inner].mean() < 0.1 * unfiltered[inner].mean()
    assert emg.normalise_to_mvc(filtered, mvc)[inner].mean() < 0.02


def test_electrode_rejects_a_low_rate():
    with pytest.raises(ValueError, match="1 kHz"):
        Electrode(rate_hz=500.0)


# --- a unit's physiology: known reductions end to end ------------------------------------


def _human(t, torque_scale):
    q = 1.2 + 0.6 * np.sin(2 * np.pi * 0.4 * t)
    dq = 0.6 * 2 * np.pi * 0.4 * np.cos(2 * np.pi * 0.4 * t)
    torque = torque_scale * (6.0 + 3.0 * np.sin(q))
    return pd.DataFrame({"t": t, "q": q, "dq": dq, "torque_human": torque})


@pytest.fixture(scope="module")
def unit_result(tmp_path_factory, catalogue):
    from exoadapt.subjects.physiology import unit_physiology
    from exoadapt.subjects.protocol import SessionProtocol, StudyUnit

    root = tmp_path_factory.mktemp("unit")
    task = catalogue.tasks["dumbbell_lift"]
    person = next(p for p in catalogue.cohort if p.id == "S01")
    unit = StudyUnit(person, task, {}, {}, seed=11)
    protocol = SessionProtocol(familiarisation_trials=1, assisted_trials=2)
    t = np.arange(0.0, 4.0, 0.001)
    for label in ("assisted_1", "assisted_2"):
        for condition, scale in (("trials", 0.6), ("unassisted", 1.0)):
            folder = root / condition / "right" / label
            folder.mkdir(parents=True)
            _human(t, scale).to_parquet(folder / "human.parquet")
    for folder, scale in (
        (root / "trials/right/familiarisation_1", 0.8),
        (root / "demo/right", 1.1),
    ):
        folder.mkdir(parents=True)
        _human(t, scale).to_parquet(folder / "human.parquet")

    def run(out):
        return unit_physiology(
            unit, protocol, root / "trials", root / "unassisted", out, demo_dir=root / "demo"
        )

    out = root / "physiology"
    return run(out), out, run


def test_a_known_torque_reduction_is_recovered_as_sEMG_and_metabolic_change(unit_result):
    summary, out, _ = unit_result
    measures = summary["per_arm"]["right"]["measures"]
    # Unsaturated, static optimisation's activations scale with the torque: 40 % less
    # torque is 40 % less activation, and the sEMG pipeline recovers it within its noise.
    assert measures["semg_BRD"]["reduction_pct"] == pytest.approx(40.0, abs=3.0)
    assert measures["semg_BIC"]["reduction_pct"] == pytest.approx(40.0, abs=3.0)
    assert 0 < measures["metabolic_elbow_muscles"]["reduction_pct"] < 40.0
    assert measures["semg_BRD"]["pairs"] == 2
    # The unpaired sessions: the unpowered demonstration and the familiarisation trial,
    # whose torques (x1.1 and x0.8 of the unassisted) order their levels.
    unpaired = {u["session"]: u for u in summary["per_arm"]["right"]["unpaired"]}
    assert sorted(unpaired) == ["demo", "familiarisation_1"]
    unassisted = measures["semg_BRD"]["unassisted"]
    assert unpaired["demo"]["semg"]["BRD"] == pytest.approx(1.1 * unassisted, rel=0.05)
    assert unpaired["familiarisation_1"]["semg"]["BRD"] == pytest.approx(0.8 * unassisted, rel=0.05)
    assert json.loads((out / "physiology.json").read_text())["per_arm"]["right"]["mvc_v"]
    table = pd.read_parquet(out / "right/assisted_1/assisted.parquet")
    assert {"t", "activation_BRD", "envelope_BRD_mvc", "metabolic_w"} <= set(table.columns)
    raw = pd.read_parquet(out / "right/assisted_1/unassisted_semg_brd.parquet")
    assert np.median(np.diff(raw["t"])) == pytest.approx(1 / 2000.0)


def test_physiology_rows_and_rerun_identical(unit_result, tmp_path, catalogue):
    import filecmp

    from exoadapt.subjects.physiology import PHYSIOLOGY_COLUMNS, physiology_rows

    summary, out, run = unit_result
    # The same sessions and seed give the same files, byte for byte (sEMG noise included).
    again = tmp_path / "again"
    assert run(again) == summary
    written = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert written == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    assert all(filecmp.cmp(out / p, again / p, shallow=False) for p in written)
    rows = physiology_rows([summary])
    assert list(rows.columns) == list(PHYSIOLOGY_COLUMNS)
    assert sorted(rows["measure"]) == [
        "metabolic_elbow_muscles",
        "semg_BIC",
        "semg_BRD",
        "semg_TRI",
    ]
    assert set(rows.loc[rows["measure"] == "metabolic_elbow_muscles", "unit"]) == {"W"}


def test_a_missing_human_table_names_the_file(tmp_path, catalogue):
    from exoadapt.errors import InputError
    from exoadapt.subjects.physiology import unit_physiology
    from exoadapt.subjects.protocol import SessionProtocol, StudyUnit

    task = catalogue.tasks["dumbbell_lift"]
    person = next(p for p in catalogue.cohort if p.id == "S01")
    unit = StudyUnit(person, task, {}, {}, seed=1)
    protocol = SessionProtocol(familiarisation_trials=0, assisted_trials=1)
    (tmp_path / "trials/right/assisted_1").mkdir(parents=True)
    with pytest.raises(InputError, match=r"assisted_1/human\.parquet"):
        unit_physiology(unit, protocol, tmp_path / "trials", tmp_path / "un", tmp_path / "out")
    broken = tmp_path / "trials/right/assisted_1/human.parquet"
    pd.DataFrame({"t": [0.0, 1.0], "q": [1.0, np.nan]}).to_parquet(broken)
    with pytest.raises(InputError, match="lacks the columns"):
        unit_physiology(unit, protocol, tmp_path / "trials", tmp_path / "un", tmp_path / "out")
