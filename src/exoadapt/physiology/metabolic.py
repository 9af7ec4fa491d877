"""Metabolic power from breath-by-breath respirometry (COSMED exports and plain CSV).

Energy equations, both without the urinary-nitrogen term (protein oxidation is not measured):

- Weir J.B. de V. (1949), "New methods for calculating metabolic rate with special reference
  to protein metabolism", J. Physiol. 109:1-9:
  kcal/min = 3.941 VO2 + 1.106 VCO2 (L/min)  [full form: - 2.17 UN, g/day, kcal/day].
  Watts use the thermochemical kilocalorie, 4184 J, so 1 kcal/min = 69.733 W
  (the International Table kilocalorie, 4186.8 J, would give 69.78 W: 0.07 % more).
- Brockway J.M. (1987), "Derivation of formulae used to calculate energy expenditure in man",
  Hum. Nutr. Clin. Nutr. 41C:463-471:
  kJ = 16.58 VO2 + 4.51 VCO2 (L)  [full form: - 5.90 N, g], i.e. W = 16.58 VO2 + 4.51 VCO2
  with the gas rates in mL/s.

Both weight VO2 by the energy of oxidising a fuel mix; at an RER of 0.7..1.0 they differ by
less than 0.4 %.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pandas as pd

from exoadapt.errors import InputError

KCAL_J = 4184.0  # thermochemical kilocalorie
WATTS_PER_KCAL_MIN = KCAL_J / 60.0
WEIR_O2_KCAL_L = 3.941
WEIR_CO2_KCAL_L = 1.106
BROCKWAY_O2_KJ_L = 16.58
BROCKWAY_CO2_KJ_L = 4.51

REQUIRED = ("t_s", "vo2_ml_min", "vco2_ml_min")

# Export column name (unit stripped) -> our column; the first three are required.
_COLUMNS = {
    "t": "t_s",
    "VO2": "vo2_ml_min",
    "VCO2": "vco2_ml_min",
    "R": "rer",
    "HR": "hr_bpm",
    "VE": "ve_l_min",
    "VT": "vt_l",
    "Rf": "rf_b_min",
    "Load1": "load_w",
    "Phase": "phase",
    "VO2/Kg": "vo2_ml_min_kg",
    "EEm": "ee_kcal_min",  # the device's own energy expenditure
}
_GAS_UNIT_SCALE = {"ml/min": 1.0, "l/min": 1000.0}
_UNIT_IN_NAME = re.compile(r"^\s*(?P<name>.*?)\s*\[(?P<unit>[^\]]*)\]\s*$")

Method = Literal["brockway", "weir"]


@dataclass(frozen=True)
class Breaths:
    """Breath-by-breath gas exchange.

    ``frame`` has t_s (s, strictly increasing), vo2_ml_min and vco2_ml_min (mL/min, STPD as
    exported) and any of rer, hr_bpm, ve_l_min, vt_l, rf_b_min, load_w, phase,
    vo2_ml_min_kg, ee_kcal_min; ``body_mass_kg`` is from the header or implied by VO2/Kg,
    else None.
    """

    frame: pd.DataFrame
    source: Path
    body_mass_kg: float | None = None

    def __len__(self) -> int:
        return len(self.frame)


@dataclass(frozen=True)
class Window:
    """A time window [start_s, end_s], both ends included."""

    start_s: float
    end_s: float


@dataclass(frozen=True)
class SteadyState:
    """Means over a window; rer is mean VCO2 / mean VO2 (ratio of means, since breath
    ratios are noisy and their mean is biased)."""

    start_s: float
    end_s: float
    n_breaths: int
    vo2_ml_min: float
    vco2_ml_min: float
    rer: float
    vo2_cv: float
    weir_w: float
    brockway_w: float

    def watts(self, method: Method = "brockway") -> float:
        if method == "brockway":
            return self.brockway_w
        if method == "weir":
            return self.weir_w
        raise ValueError(f"unknown method {method!r}: use 'brockway' or 'weir'")


# --- energy -------------------------------------------------------------------------------


def weir_watts(vo2_ml_min: npt.ArrayLike, vco2_ml_min: npt.ArrayLike) -> Any:
    """Weir (1949) without urinary nitrogen: kcal/min = 3.941 VO2 + 1.106 VCO2 (L/min),
    1 kcal/min = 4184/60 W. Scalars give a float, arrays an array."""
    vo2 = np.asarray(vo2_ml_min, dtype=float) / 1000.0
    vco2 = np.asarray(vco2_ml_min, dtype=float) / 1000.0
    watts = (WEIR_O2_KCAL_L * vo2 + WEIR_CO2_KCAL_L * vco2) * WATTS_PER_KCAL_MIN
    return float(watts) if watts.ndim == 0 else watts


def brockway_watts(vo2_ml_min: npt.ArrayLike, vco2_ml_min: npt.ArrayLike) -> Any:
    """Brockway (1987) without urinary nitrogen: W = 16.58 VO2 + 4.51 VCO2 (mL/s).
    Scalars give a float, arrays an array."""
    vo2 = np.asarray(vo2_ml_min, dtype=float) / 60.0
    vco2 = np.asarray(vco2_ml_min, dtype=float) / 60.0
    watts = BROCKWAY_O2_KJ_L * vo2 + BROCKWAY_CO2_KJ_L * vco2
    return float(watts) if watts.ndim == 0 else watts


# --- readers ------------------------------------------------------------------------------


def read_breaths(path: str | Path) -> Breaths:
    """Read a COSMED workbook (.xlsx) or a breath-by-breath CSV (.csv), by suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".xlsx":
        return read_cosmed(path)
    if suffix == ".csv":
        return read_breath_csv(path)
    raise InputError(path, f"unknown suffix {path.suffix!r}: expected .xlsx or .csv")


def read_cosmed(path: str | Path) -> Breaths:
    """Read a COSMED breath-by-breath export (.xlsx): a header block in the first columns,
    the data table beside it with a row of names (t, Rf, VT, VE, VO2, VCO2, ...) then a row of
    units. t is hh:mm:ss since the start of the test, kept on that origin."""
    path = Path(path)
    try:
        raw = pd.read_excel(path, header=None, dtype=object, engine="openpyxl")
    except Exception as exc:  # openpyxl raises many types for a non-workbook
        raise InputError(path, f"not a readable .xlsx workbook ({exc})") from exc
    head_row, head_col = _find_header(raw, path)
    names = [_cell_text(v) for v in raw.iloc[head_row, head_col:]]
    units_row = raw.iloc[head_row + 1, head_col:] if head_row + 1 < len(raw) else None
    units = [_cell_text(v) for v in units_row] if units_row is not None else [""] * len(names)
    body = raw.iloc[head_row + 2 :, head_col:]
    body = body.loc[~body.isna().all(axis=1)]  # trailing blank rows
    first_data_row = head_row + 2
    columns: dict[str, tuple[pd.Series, str]] = {}
    for i, (name, unit) in enumerate(zip(names, units, strict=True)):
        if name in _COLUMNS and _COLUMNS[name] not in columns:
            columns[_COLUMNS[name]] = (body.iloc[:, i].reset_index(drop=True), unit)
    mass = _header_body_mass(raw.iloc[:100, :head_col])
    # Excel rows are 1-based; the data start one row below the units row.
    return _build(path, columns, first_line=first_data_row + 1, mass=mass, day_fraction=True)


def read_breath_csv(path: str | Path) -> Breaths:
    """Read a breath-by-breath CSV: columns t (s, or h:mm:ss text), VO2 and VCO2
    (mL/min, or L/min when the name says ``[l/min]``); names may carry a unit in brackets,
    e.g. ``VO2 [ml/min]``, or be ours (t_s, vo2_ml_min, ...)."""
    path = Path(path)
    try:
        raw = pd.read_csv(path, dtype=object)
    except Exception as exc:
        raise InputError(path, f"not a readable CSV ({exc})") from exc
    ours = set(_COLUMNS.values())
    columns: dict[str, tuple[pd.Series, str]] = {}
    for col in raw.columns:
        match = _UNIT_IN_NAME.match(str(col))
        name, unit = (match["name"], match["unit"]) if match else (str(col).strip(), "")
        key = name if name in ours else _COLUMNS.get(name)
        if key is not None and key not in columns:
            columns[key] = (raw[col], unit)
    # Line 1 is the header.
    return _build(path, columns, first_line=2, mass=None, day_fraction=False)


def _find_header(raw: pd.DataFrame, path: Path) -> tuple[int, int]:
    for r in range(min(len(raw), 200)):
        cells = [_cell_text(v) for v in raw.iloc[r]]
        for c, text in enumerate(cells):
            if text == "t" and {"VO2", "VCO2"} <= set(cells[c:]):
                return r, c
    raise InputError(path, "no header row with columns t, VO2 and VCO2", "header")


def _cell_text(value: object) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return str(value).strip()


def _header_body_mass(block: pd.DataFrame) -> float | None:
    for r in range(len(block)):
        row = list(block.iloc[r])
        for c, value in enumerate(row[:-1]):
            if _cell_text(value).lower().startswith("weight (kg)"):
                for v in row[c + 1 :]:
                    mass = pd.to_numeric(pd.Series([v]), errors="coerce").iloc[0]
                    if pd.notna(mass) and mass > 0:
                        return float(mass)
    return None


def _to_seconds(value: object, day_fraction: bool) -> float:
    """One time cell to seconds: h:mm:ss[.f] or mm:ss text, a time or timedelta, a number."""
    if isinstance(value, dt.timedelta):
        return value.total_seconds()
    if isinstance(value, dt.time):
        return value.hour * 3600 + value.minute * 60 + value.second + value.microsecond / 1e6
    if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
        # An Excel time cell not converted by openpyxl is a fraction of a day.
        return float(value) * 86400.0 if day_fraction else float(value)
    text = _cell_text(value).replace(",", ".")
    if ":" in text:
        parts = [float(p) for p in text.split(":")]
        if len(parts) > 3:
            raise ValueError(text)
        return sum(p * 60.0**i for i, p in enumerate(reversed(parts)))
    return float(text)


def _build(
    path: Path,
    columns: dict[str, tuple[pd.Series, str]],
    *,
    first_line: int,
    mass: float | None,
    day_fraction: bool,
) -> Breaths:
    missing = [key for key in REQUIRED if key not in columns]
    if missing:
        raise InputError(path, "missing required column (t, VO2 and VCO2 needed)", missing[0])
    times, t_unit = columns["t_s"]
    if len(times) == 0:
        raise InputError(path, "no breaths in the table", "t_s")
    frame = pd.DataFrame(index=range(len(times)))
    t_s = np.full(len(times), np.nan)
    # Numbers in a workbook's hh:mm:ss column are day fractions; in a CSV they are seconds
    # whatever the label says (the whippr subset keeps the label but holds seconds).
    as_days = day_fraction and t_unit.lower() == "hh:mm:ss"
    for i, value in enumerate(times):
        try:
            t_s[i] = _to_seconds(value, as_days)
        except (TypeError, ValueError):
            t_s[i] = np.nan
    frame["t_s"] = t_s
    for key, (series, unit) in columns.items():
        if key == "t_s":
            continue
        values = pd.to_numeric(series.reset_index(drop=True), errors="coerce").astype(float)
        if key in ("vo2_ml_min", "vco2_ml_min"):
            scale = _GAS_UNIT_SCALE.get(unit.lower().replace(" ", ""))
            if unit and scale is None:
                raise InputError(path, f"unit {unit!r} not understood (ml/min or l/min)", key)
            values = values * (scale or 1.0)
        frame[key] = values.to_numpy()
    for key in REQUIRED:
        bad = np.flatnonzero(~np.isfinite(frame[key].to_numpy()))
        if bad.size:
            raise InputError(
                path,
                f"{bad.size} non-numeric or missing value(s), first at line {first_line + bad[0]}",
                key,
            )
    for key in ("vo2_ml_min", "vco2_ml_min"):
        neg = np.flatnonzero(frame[key].to_numpy() < 0)
        if neg.size:
            raise InputError(path, f"negative value at line {first_line + neg[0]}", key)
    steps = np.diff(frame["t_s"].to_numpy())
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise InputError(path, f"times not strictly increasing at line {first_line + i}", "t_s")
    if mass is None and "vo2_ml_min_kg" in frame:
        mass = _implied_mass(frame)
    return Breaths(frame=frame, source=path, body_mass_kg=mass)


def _implied_mass(frame: pd.DataFrame) -> float | None:
    per_kg = frame["vo2_ml_min_kg"].to_numpy()
    ok = np.isfinite(per_kg) & (per_kg > 0)
    if not ok.any():
        return None
    ratio = frame["vo2_ml_min"].to_numpy()[ok] / per_kg[ok]
    # Only trust it when the export used one mass throughout.
    if np.ptp(ratio) > 1e-6 * np.median(ratio):
        return None
    return round(float(np.median(ratio)), 3)


# --- steady state -------------------------------------------------------------------------


def steady_state(
    breaths: Breaths, start_s: float, end_s: float, *, min_breaths: int = 3
) -> SteadyState:
    """Means of VO2 and VCO2 over the breaths with start_s <= t <= end_s, and the energy
    rates of those means (Weir 1949, Brockway 1987)."""
    if not end_s > start_s:
        raise ValueError(f"window end {end_s} s must be after its start {start_s} s")
    f = breaths.frame
    sel = f.loc[(f["t_s"] >= start_s) & (f["t_s"] <= end_s)]
    if len(sel) < min_breaths:
        raise InputError(
            breaths.source,
            f"window {start_s:g}..{end_s:g} s holds {len(sel)} breath(s), {min_breaths} needed",
            "t_s",
        )
    vo2 = float(sel["vo2_ml_min"].mean())
    vco2 = float(sel["vco2_ml_min"].mean())
    return SteadyState(
        start_s=float(start_s),
        end_s=float(end_s),
        n_breaths=len(sel),
        vo2_ml_min=vo2,
        vco2_ml_min=vco2,
        rer=vco2 / vo2 if vo2 > 0 else math.nan,
        vo2_cv=_cv(sel["vo2_ml_min"].to_numpy()),
        weir_w=weir_watts(vo2, vco2),
        brockway_w=brockway_watts(vo2, vco2),
    )


def _cv(x: np.ndarray) -> float:
    mean = float(np.mean(x))
    return float(np.std(x, ddof=1) / mean) if len(x) > 1 and mean > 0 else math.nan


def steady_state_windows(
    breaths: Breaths,
    window_s: float = 120.0,
    *,
    stage_ends_s: Sequence[float] | None = None,
    max_cv: float = 0.10,
    max_drift: float = 0.05,
    step_s: float = 10.0,
    min_breaths: int = 10,
) -> list[Window]:
    """Steady-state windows of length ``window_s``.

    With ``stage_ends_s`` (the times each stage ends, from the protocol): the last
    ``window_s`` of each stage, [end - window_s, end].

    Without: windows [t0, t0 + window_s] slid by ``step_s`` from the first breath are steady
    when they hold at least ``min_breaths`` breaths, the breath-by-breath VO2 coefficient of
    variation (SD/mean) is at most ``max_cv`` and the drift of a straight-line fit of VO2 over
    the window (slope * window_s) is at most ``max_drift`` of the window's mean. Overlapping
    or touching steady windows form one plateau, and each plateau gives its last window
    (the one furthest into the stage, where the kinetics have settled most). The CV alone
    passes windows on the tail of an on- or off-transient; the drift test rejects them.
    Breath-by-breath VO2 at rest scatters by ~20 % (CV), so the defaults find exercise
    plateaus; find rest with ``stage_ends_s`` or with looser thresholds.
    """
    if window_s <= 0 or step_s <= 0:
        raise ValueError("window_s and step_s must be positive")
    t = breaths.frame["t_s"].to_numpy()
    if stage_ends_s is not None:
        windows = []
        for end in stage_ends_s:
            if end - window_s < t[0] or end > t[-1] + step_s:
                raise InputError(
                    breaths.source,
                    f"stage end {end:g} s leaves no {window_s:g} s window inside "
                    f"{t[0]:g}..{t[-1]:g} s",
                    "t_s",
                )
            windows.append(Window(float(end - window_s), float(end)))
        return windows
    vo2 = breaths.frame["vo2_ml_min"].to_numpy()
    steady: list[Window] = []
    for t0 in np.arange(t[0], t[-1] - window_s + 1e-9, step_s):
        sel = (t >= t0) & (t <= t0 + window_s)
        if sel.sum() < min_breaths:
            continue
        x, y = t[sel], vo2[sel]
        mean = float(y.mean())
        slope = float(np.polyfit(x, y, 1)[0])
        if _cv(y) <= max_cv and abs(slope) * window_s <= max_drift * mean:
            steady.append(Window(float(t0), float(t0 + window_s)))
    plateaus: list[Window] = []
    for w in steady:
        if plateaus and w.start_s <= plateaus[-1].end_s:
            plateaus[-1] = w  # same plateau: keep its latest window
        else:
            plateaus.append(w)
    return plateaus


def net_metabolic_power(
    exercise: SteadyState,
    resting: SteadyState,
    *,
    method: Method = "brockway",
    body_mass_kg: float | None = None,
) -> float:
    """Exercise minus resting metabolic power, W (W/kg when ``body_mass_kg`` is given)."""
    net = exercise.watts(method) - resting.watts(method)
    if body_mass_kg is None:
        return net
    if not body_mass_kg > 0:
        raise ValueError(f"body mass must be positive, got {body_mass_kg}")
    return net / body_mass_kg


def summarize(breaths: Breaths, windows: Sequence[Window | tuple[float, float]]) -> pd.DataFrame:
    """One row per window: start_s, end_s, n_breaths, VO2 and VCO2 (mL/min), RER, VO2 CV,
    Weir and Brockway watts and their difference in percent of Weir."""
    rows = []
    for w in windows:
        start, end = (w.start_s, w.end_s) if isinstance(w, Window) else w
        s = steady_state(breaths, start, end)
        rows.append(
            {
                "start_s": s.start_s,
                "end_s": s.end_s,
                "n_breaths": s.n_breaths,
                "vo2_ml_min": s.vo2_ml_min,
                "vco2_ml_min": s.vco2_ml_min,
                "rer": s.rer,
                "vo2_cv": s.vo2_cv,
                "weir_w": s.weir_w,
                "brockway_w": s.brockway_w,
                "brockway_vs_weir_pct": 100.0 * (s.brockway_w - s.weir_w) / s.weir_w,
            }
        )
    return pd.DataFrame(rows)
