"""Respirometry: COSMED/CSV readers, Weir and Brockway energy, steady-state windows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from exoadapt.errors import InputError
from exoadapt.physiology.metabolic import (
    Breaths,
    Window,
    brockway_watts,
    net_metabolic_power,
    read_breath_csv,
    read_breaths,
    read_cosmed,
    steady_state,
    steady_state_windows,
    summarize,
    weir_watts,
)

DATA = Path(__file__).resolve().parents[1] / "resources" / "metabolic_whippr_cosmed"
XLSX = DATA / "example_cosmed.xlsx"
CSV = DATA / "example_cosmed_bxb_subset.csv"
# whippr's example: 6 min stages, rest / moderate exercise alternating, three transitions.
STAGE_ENDS_S = (360.0, 720.0, 1080.0, 1440.0, 1800.0, 2160.0)


@pytest.fixture(scope="module")
def cosmed() -> Breaths:
    return read_cosmed(XLSX)


@pytest.fixture(scope="module")
def bxb_csv() -> Breaths:
    return read_breath_csv(CSV)


# --- readers on the real files ------------------------------------------------------------


def test_xlsx_matches_source_md(cosmed: Breaths) -> None:
    f = cosmed.frame
    assert len(cosmed) == 754
    assert f["vo2_ml_min"].min() == pytest.approx(380, abs=0.5)
    assert f["vo2_ml_min"].max() == pytest.approx(3493, abs=0.5)
    assert f["t_s"].iloc[0] == 2.0
    assert f["t_s"].iloc[-1] == 2160.0
    assert f["vo2_ml_min"].dtype == float
    assert {"rer", "hr_bpm", "ve_l_min", "load_w"} <= set(f.columns)
    assert cosmed.source == XLSX
    assert cosmed.body_mass_kg == pytest.approx(83.0)  # implied by VO2/Kg; header blank


def test_xlsx_and_csv_agree(cosmed: Breaths, bxb_csv: Breaths) -> None:
    a, b = cosmed.frame, bxb_csv.frame
    assert len(a) == len(b) == 754
    np.testing.assert_allclose(a["t_s"], b["t_s"], atol=0.5)
    np.testing.assert_allclose(a["vo2_ml_min"], b["vo2_ml_min"], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(a["vco2_ml_min"], b["vco2_ml_min"], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(a["rer"], b["rer"], rtol=1e-9)


def test_read_breaths_dispatches(tmp_path: Path) -> None:
    assert len(read_breaths(XLSX)) == len(read_breaths(CSV)) == 754
    with pytest.raises(InputError, match="unknown suffix") as err:
        read_breaths(tmp_path / "breaths.txt")
    assert "breaths.txt" in str(err.value)


def test_csv_with_our_names_hms_times_and_litres(tmp_path: Path) -> None:
    path = tmp_path / "b.csv"
    path.write_text("t,VO2 [l/min],VCO2 [l/min],HR\n0:00:01,1.0,0.8,90\n0:01:00.5,2.0,1.7,\n")
    f = read_breath_csv(path).frame
    assert f["t_s"].tolist() == [1.0, 60.5]
    assert f["vo2_ml_min"].tolist() == [1000.0, 2000.0]
    assert f["vco2_ml_min"].tolist() == [800.0, 1700.0]
    assert np.isnan(f["hr_bpm"].iloc[1])  # optional columns may have gaps


# --- energy -------------------------------------------------------------------------------


def test_energy_hand_computed() -> None:
    vo2, vco2 = 2000.0, 1800.0  # mL/min, RER 0.9
    # Weir: (3.941 * 2.0 + 1.106 * 1.8) kcal/min * 4184 J / 60 s
    weir = (3.941 * 2.0 + 1.106 * 1.8) * 4184.0 / 60.0
    # Brockway: 16.58 * (2000/60) + 4.51 * (1800/60) W
    brockway = 16.58 * 2000.0 / 60.0 + 4.51 * 1800.0 / 60.0
    assert weir == pytest.approx(688.4633, abs=1e-3)
    assert brockway == pytest.approx(687.9667, abs=1e-3)
    assert weir_watts(vo2, vco2) == pytest.approx(weir, rel=1e-12)
    assert brockway_watts(vo2, vco2) == pytest.approx(brockway, rel=1e-12)
    assert isinstance(weir_watts(vo2, vco2), float)
    assert abs(brockway / weir - 1.0) < 0.01


def test_energy_arrays_and_rer_range() -> None:
    vo2 = np.full(4, 1000.0)
    rer = np.array([0.7, 0.8, 0.9, 1.0])
    w, b = weir_watts(vo2, rer * vo2), brockway_watts(vo2, rer * vo2)
    assert w.shape == b.shape == (4,)
    assert np.all(np.abs(b / w - 1.0) < 0.004)
    assert np.all(np.diff(w) > 0)  # more CO2 per O2 (carbohydrate) releases more per litre O2


def test_weir_close_to_the_devices_own_ee(cosmed: Breaths) -> None:
    f = cosmed.frame
    ours = weir_watts(f["vo2_ml_min"], f["vco2_ml_min"]) / (4184.0 / 60.0)
    ratio = ours / f["ee_kcal_min"].to_numpy()
    assert np.all(np.abs(ratio - 1.0) < 0.02)


# --- steady state on the real file ---------------------------------------------------------


def test_cv_rule_finds_the_three_exercise_plateaus(cosmed: Breaths) -> None:
    windows = steady_state_windows(cosmed, window_s=120)
    assert len(windows) == 3
    for w, stage_end in zip(windows, STAGE_ENDS_S[1::2], strict=True):
        assert w.end_s - w.start_s == pytest.approx(120)
        # within the exercise stage, at most the mouth's delay (~20 s) past its end
        assert stage_end - 360 < w.start_s and w.end_s <= stage_end + 20
    table = summarize(cosmed, windows)
    assert table["vo2_ml_min"].between(2900, 3200).all()
    assert (table["vo2_cv"] <= 0.10).all()
    assert table["rer"].between(0.85, 1.0).all()


def test_brockway_and_weir_agree_on_plateaus(cosmed: Breaths) -> None:
    windows = steady_state_windows(cosmed, stage_ends_s=STAGE_ENDS_S)
    table = summarize(cosmed, windows)
    print(table.to_string())  # pytest -s shows the numbers
    assert len(table) == 6
    assert (table["brockway_vs_weir_pct"].abs() < 1.0).all()
    # the measured gap is about -0.1 %: Brockway's VO2 weight is higher, its VCO2 weight lower
    assert table["brockway_vs_weir_pct"].between(-0.2, 0.0).all()
    rest, ex = table.iloc[0::2], table.iloc[1::2]
    assert rest["brockway_w"].between(300, 420).all()
    assert ex["brockway_w"].between(1000, 1120).all()


def test_net_of_resting_baseline_positive(cosmed: Breaths) -> None:
    resting = steady_state(cosmed, 240, 360)
    assert resting.n_breaths > 20
    for w in steady_state_windows(cosmed):
        ex = steady_state(cosmed, w.start_s, w.end_s)
        for method in ("brockway", "weir"):
            net = net_metabolic_power(ex, resting, method=method)
            assert 600 < net < 800
            per_kg = net_metabolic_power(ex, resting, method=method, body_mass_kg=83.0)
            assert per_kg == pytest.approx(net / 83.0)
    with pytest.raises(ValueError, match="method"):
        net_metabolic_power(resting, resting, method="lusk")  # type: ignore[arg-type]


def test_steady_state_means_and_empty_window(cosmed: Breaths) -> None:
    s = steady_state(cosmed, 600, 700)
    f = cosmed.frame
    sel = f[(f["t_s"] >= 600) & (f["t_s"] <= 700)]
    assert s.n_breaths == len(sel)
    assert s.vo2_ml_min == pytest.approx(sel["vo2_ml_min"].mean())
    assert s.rer == pytest.approx(sel["vco2_ml_min"].mean() / sel["vo2_ml_min"].mean())
    assert s.brockway_w == pytest.approx(brockway_watts(s.vo2_ml_min, s.vco2_ml_min))
    with pytest.raises(InputError, match="holds 0 breath") as err:
        steady_state(cosmed, 5000, 5100)
    assert XLSX.name in str(err.value)
    with pytest.raises(InputError, match="stage end"):
        steady_state_windows(cosmed, stage_ends_s=[60.0])
    assert summarize(cosmed, [Window(600, 700), (240, 360)])["n_breaths"].min() > 20


def test_stage_rule_gives_last_window_of_each_stage(cosmed: Breaths) -> None:
    windows = steady_state_windows(cosmed, window_s=60, stage_ends_s=STAGE_ENDS_S)
    assert [(w.start_s, w.end_s) for w in windows] == [(e - 60, e) for e in STAGE_ENDS_S]


# --- bad input ----------------------------------------------------------------------------

GOOD = "t,VO2,VCO2\n1,500,400\n3,520,410\n6,510,405\n"


def _write(tmp_path: Path, text: str, name: str = "bad.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_good_csv_reads(tmp_path: Path) -> None:
    assert len(read_breath_csv(_write(tmp_path, GOOD))) == 3


@pytest.mark.parametrize(
    ("text", "field", "problem"),
    [
        ("t,VCO2\n1,400\n3,410\n", "vo2_ml_min", "missing required column"),
        ("t,VO2,VCO2\n1,500,400\n3,,410\n6,,405\n9,510,400\n", "vo2_ml_min", "line 3"),
        ("t,VO2,VCO2\n1,500,400\n3,abc,410\n", "vo2_ml_min", "non-numeric"),
        ("t,VO2,VCO2\n1,500,400\n5,520,410\n4,510,405\n", "t_s", "not strictly increasing"),
        ("t,VO2,VCO2\n1,500,400\n1,520,410\n", "t_s", "not strictly increasing"),
        ("t,VO2,VCO2\n1,-500,400\n", "vo2_ml_min", "negative"),
        ("t,VO2 [kcal],VCO2\n1,500,400\n", "vo2_ml_min", "unit"),
        ("t,VO2,VCO2\n", "t_s", "no breaths"),
    ],
)
def test_bad_csv(tmp_path: Path, text: str, field: str, problem: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=problem) as err:
        read_breaths(path)
    assert err.value.key == field
    assert str(path) in str(err.value)


def test_garbage_xlsx(tmp_path: Path) -> None:
    path = tmp_path / "garbage.xlsx"
    path.write_bytes(b"PK\x03\x04 this is not really a workbook" + bytes(range(256)))
    with pytest.raises(InputError, match="not a readable") as err:
        read_breaths(path)
    assert str(path) in str(err.value)


def test_xlsx_without_header(tmp_path: Path) -> None:
    path = tmp_path / "noheader.xlsx"
    pd.DataFrame({"time": [1, 2], "oxygen": [500, 510]}).to_excel(path, index=False)
    with pytest.raises(InputError, match="no header row") as err:
        read_cosmed(path)
    assert err.value.key == "header"
    assert str(path) in str(err.value)


def test_xlsx_nan_run_names_the_excel_row(tmp_path: Path) -> None:
    rows = [
        ["Weight (Kg):", 70, "t", "VO2", "VCO2"],
        [None, None, "hh:mm:ss", "ml/min", "ml/min"],
        [None, None, "00:00:02", 500.0, 400.0],
        [None, None, "00:00:05", None, 410.0],
        [None, None, "00:00:08", 520.0, 415.0],
    ]
    path = tmp_path / "gap.xlsx"
    pd.DataFrame(rows).to_excel(path, index=False, header=False)
    with pytest.raises(InputError, match="line 4") as err:
        read_cosmed(path)
    assert err.value.key == "vo2_ml_min"
    rows[3][3] = 510.0
    pd.DataFrame(rows).to_excel(path, index=False, header=False)
    b = read_cosmed(path)
    assert b.frame["t_s"].tolist() == [2.0, 5.0, 8.0]
    assert b.body_mass_kg == 70.0
