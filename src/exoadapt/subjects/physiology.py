"""The twin's sEMG and metabolic power for one subject and task, assisted against unassisted.

For each scored trial and its unassisted pair (the same intended motion without the
device, ``exoadapt.subjects.sessions``), the human's elbow torque along the recorded motion
(``human.parquet``) is shared among MyoArm's elbow muscles by static optimisation
(``exoadapt.physiology.myoarm``). From the activations:

* sEMG: a raw 2 kHz signal per electrode (``exoadapt.physiology.simulated_emg``) through
  the one processing pipeline (``exoadapt.physiology.emg``), normalised to the subject's
  simulated MVC of that electrode; the level is the mean normalised envelope after the
  first ``SETTLE_S`` (the session's start-up transient). Electrodes: brachioradialis
  (``BRD``, the paper's), biceps (both heads) and triceps (long and lateral heads), a
  multi-head electrode's activation being the heads' mean weighted by their F0;
* metabolic power of the elbow muscles (``exoadapt.physiology.energy``, Umberger 2003).

Reduction per measure: ``100 (unassisted - assisted) / unassisted`` per pair, averaged.
The familiarisation trials and the unpowered demonstration get the same measures, unpaired.
Written: ``physiology.json`` (levels per session, the pairs and their means), per session
and condition a 100 Hz table of the activations, envelopes and metabolic power, and the
raw BRD signal.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from exoadapt.errors import InputError
from exoadapt.io import atomic_write_json
from exoadapt.physiology import emg
from exoadapt.physiology.energy import elbow_metabolic_power
from exoadapt.physiology.myoarm import ElbowMuscles, activations_along, elbow_muscles
from exoadapt.physiology.simulated_emg import Electrode, mvc_trial, raw_semg
from exoadapt.subjects.protocol import SessionProtocol, StudyUnit
from exoadapt.subjects.sessions import HUMAN_FILE, during_session
from exoadapt.timeseries import resample, uniform_grid

ELECTRODES: Mapping[str, tuple[str, ...]] = {
    "BRD": ("BRD",),
    "BIC": ("BIClong", "BICshort"),
    "TRI": ("TRIlong", "TRIlat"),
}
SETTLE_S = 0.5
TABLE_RATE_HZ = 100.0
METABOLIC = "metabolic_elbow_muscles"
SUMMARY_FILE = "physiology.json"
PHYSIOLOGY_COLUMNS = (
    "subject",
    "task",
    "task_index",
    "arm",
    "measure",
    "unit",
    "assisted",
    "unassisted",
    "reduction_pct",
    "pairs",
    "simulated",
)


@dataclass(frozen=True)
class ConditionResult:
    """One trial in one condition: sEMG levels (MVC fractions) and mean metabolic power."""

    semg_levels: dict[str, float]
    metabolic_w: float
    reserve_rms_nm: float
    table: pd.DataFrame  # 100 Hz
    raw_brd: pd.DataFrame  # 2 kHz


def stream(seed: int, *labels: str) -> np.random.Generator:
    """A generator of its own for each seed and labels (stable across runs and machines)."""
    keys = [zlib.crc32(label.encode()) for label in labels]
    return np.random.default_rng(np.random.SeedSequence([seed, *keys]))


def electrode_activation(muscles: ElbowMuscles, activation: np.ndarray, heads: Iterable[str]):
    index = [muscles.index(name) for name in heads]
    weights = muscles.max_force_n[index]
    return activation[:, index] @ weights / weights.sum()


def mvc_levels(electrode: Electrode, seed: int, subject: str, arm: str) -> dict[str, float]:
    """The subject's MVC reference per electrode (the envelope's peak 500 ms mean)."""
    return {
        name: emg.mvc_from(
            emg.process(
                mvc_trial(electrode, stream(seed, subject, arm, "mvc", name)), electrode.rate_hz
            ),
            electrode.rate_hz,
        )
        for name in ELECTRODES
    }


def condition_result(
    human: pd.DataFrame,
    muscles: ElbowMuscles,
    electrode: Electrode,
    mvc: Mapping[str, float],
    stream_of: Callable[[str], np.random.Generator],
) -> ConditionResult:
    """sEMG and metabolic power of one recorded motion (``human.parquet`` columns)."""
    t = human["t"].to_numpy(float)
    point, activations = activations_along(
        muscles,
        human["q"].to_numpy(float),
        human["dq"].to_numpy(float),
        human["torque_human"].to_numpy(float),
    )
    power = elbow_metabolic_power(muscles, point, activations)
    settled = t >= t[0] + SETTLE_S
    grid, speed = resample(t, np.abs(human["dq"].to_numpy(float)), electrode.rate_hz)
    grid_settled = grid >= t[0] + SETTLE_S
    table_t = uniform_grid(t[0], t[-1], TABLE_RATE_HZ)
    table = {"t": table_t}
    levels, raw_brd = {}, None
    for name, heads in ELECTRODES.items():
        a = electrode_activation(muscles, activations.activation, heads)
        _, a_fast = resample(t, a, electrode.rate_hz)
        raw = raw_semg(a_fast, speed, electrode, stream_of(name))
        envelope = emg.normalise_to_mvc(emg.process(raw, electrode.rate_hz), mvc[name])
        levels[name] = emg.envelope_mean(envelope[grid_settled])
        table[f"activation_{name}"] = np.interp(table_t, t, a)
        table[f"envelope_{name}_mvc"] = np.interp(table_t, grid, envelope)
        if name == "BRD":
            raw_brd = pd.DataFrame({"t": grid, "BRD_v": raw.astype(np.float32)})
    table["metabolic_w"] = np.interp(table_t, t, power.total_w)
    table["reserve_nm"] = np.interp(table_t, t, activations.reserve_nm)
    return ConditionResult(
        semg_levels=levels,
        metabolic_w=float(np.mean(power.total_w[settled])),
        reserve_rms_nm=float(np.sqrt(np.mean(activations.reserve_nm[settled] ** 2))),
        table=pd.DataFrame(table),
        raw_brd=raw_brd,
    )


def reduction_pct(assisted: float, unassisted: float) -> float:
    """``100 (unassisted - assisted) / unassisted``: positive when assistance lowered it."""
    return 100.0 * (unassisted - assisted) / unassisted if unassisted > 0 else float("nan")


def unit_physiology(
    unit: StudyUnit,
    protocol: SessionProtocol,
    trials_dir: Path,
    unassisted_dir: Path,
    out: Path,
    electrode: Electrode | None = None,
    demo_dir: Path | None = None,
) -> dict:
    """Every scored trial of the unit against its unassisted pair, and (unpaired) the
    familiarisation trials and, with ``demo_dir``, the unpowered demonstration; files
    under ``out``."""
    electrode = electrode or Electrode()
    muscles = elbow_muscles()
    subject, task = unit.person.id, unit.task.id
    per_arm = {}
    for arm in unit.arms:
        mvc = mvc_levels(electrode, unit.seed, subject, arm)

        def session(source: Path, label: str, condition: str, arm=arm, mvc=mvc):
            return _session(
                source / HUMAN_FILE,
                out / arm / label,
                condition,
                muscles,
                electrode,
                mvc,
                stream_of=lambda name: stream(
                    unit.seed, subject, task, arm, label, condition, name
                ),
            )

        pairs, unpaired = [], []
        if demo_dir is not None:
            unpaired.append(("demo", "unpowered", session(demo_dir / arm, "demo", "unpowered")))
        for label, scored in protocol.trial_labels():
            assisted = session(trials_dir / arm / label, label, "assisted")
            if not scored:
                unpaired.append((label, "assisted", assisted))
                continue
            unassisted = session(unassisted_dir / arm / label, label, "unassisted")
            pairs.append(_pair(label, assisted, unassisted))
        per_arm[arm] = {
            "mvc_v": mvc,
            "pairs": pairs,
            "measures": measure_means(pairs),
            "unpaired": [
                {
                    "session": label,
                    "condition": condition,
                    "semg": result.semg_levels,
                    METABOLIC: result.metabolic_w,
                    "reserve_rms_nm": result.reserve_rms_nm,
                }
                for label, condition, result in unpaired
            ],
        }
    summary = {
        "subject": subject,
        "task": task,
        "task_index": unit.task.evaluation.index if unit.task.evaluation else None,
        "simulated": True,
        "model": muscles.source,
        "energy_model": "Umberger, Gerritsen & Martin 2003",
        "electrode": {
            "rate_hz": electrode.rate_hz,
            "mvc_rms_v": electrode.mvc_rms_v,
            "noise_rms_v": electrode.noise_rms_v,
            "artefact_v_per_rad_s": electrode.artefact_v_per_rad_s,
        },
        "settle_s": SETTLE_S,
        "per_arm": per_arm,
    }
    atomic_write_json(out / SUMMARY_FILE, summary)
    return summary


def _session(
    human_file: Path,
    folder: Path,
    condition: str,
    muscles: ElbowMuscles,
    electrode: Electrode,
    mvc: Mapping[str, float],
    stream_of: Callable[[str], np.random.Generator],
) -> ConditionResult:
    """One session's physiology, its tables written to ``folder``."""
    result = condition_result(_read_human(human_file), muscles, electrode, mvc, stream_of)
    folder.mkdir(parents=True, exist_ok=True)
    result.table.to_parquet(folder / f"{condition}.parquet", index=False)
    result.raw_brd.to_parquet(folder / f"{condition}_semg_brd.parquet", index=False)
    return result


def _pair(label: str, assisted: ConditionResult, unassisted: ConditionResult) -> dict:
    """One assisted trial against its unassisted pair, per measure."""

    def measure(a: float, u: float) -> dict:
        return {"assisted": a, "unassisted": u, "reduction_pct": reduction_pct(a, u)}

    return {
        "trial": label,
        "semg": {
            name: measure(assisted.semg_levels[name], unassisted.semg_levels[name])
            for name in ELECTRODES
        },
        METABOLIC: measure(assisted.metabolic_w, unassisted.metabolic_w),
        "reserve_rms_nm": {
            "assisted": assisted.reserve_rms_nm,
            "unassisted": unassisted.reserve_rms_nm,
        },
    }


def measure_means(
    pairs: list[dict], electrodes: Iterable[str] = tuple(ELECTRODES), metabolic: bool = True
) -> dict[str, dict]:
    """Per measure: mean levels over the pairs and the mean of the per-pair reductions."""

    def of(select) -> dict:
        values = [select(pair) for pair in pairs]
        return {
            key: float(np.mean([v[key] for v in values]))
            for key in ("assisted", "unassisted", "reduction_pct")
        } | {"pairs": len(values)}

    measures = {f"semg_{name}": of(lambda pair, n=name: pair["semg"][n]) for name in electrodes}
    if metabolic:
        measures[METABOLIC] = of(lambda pair: pair[METABOLIC])
    return measures


def _read_human(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise InputError(path, "missing: the twin writes the human's torque for each session")
    frame = pd.read_parquet(path)
    missing = [c for c in ("t", "q", "dq", "torque_human") if c not in frame.columns]
    if missing:
        raise InputError(path, f"lacks the columns {missing}")
    frame = during_session(frame, path.parent)  # without the session's damped stop
    values = frame[["t", "q", "dq", "torque_human"]].to_numpy(float)
    if len(frame) < 100 or not np.all(np.isfinite(values)):
        raise InputError(path, "needs at least 100 finite samples of t, q, dq, torque_human")
    return frame


def physiology_rows(summaries: Iterable[dict]) -> pd.DataFrame:
    """The study's physiology table: one row per subject, task, arm and measure."""
    rows = []
    for summary in summaries:
        for arm, values in summary["per_arm"].items():
            for measure, m in values["measures"].items():
                rows.append(
                    {
                        "subject": summary["subject"],
                        "task": summary["task"],
                        "task_index": summary["task_index"],
                        "arm": arm,
                        "measure": measure,
                        "unit": "W" if measure == METABOLIC else "MVC fraction",
                        "assisted": m["assisted"],
                        "unassisted": m["unassisted"],
                        "reduction_pct": m["reduction_pct"],
                        "pairs": m["pairs"],
                        "simulated": summary["simulated"],
                    }
                )
    return pd.DataFrame(rows, columns=list(PHYSIOLOGY_COLUMNS))
