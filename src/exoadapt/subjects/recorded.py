"""Real sessions recorded on a rig, picked up instead of the twin's.

Place a subject's recordings for a task under ``<hardware.recorded>/{subject}/{task}/``
(default ``sessions/``), one CAN traffic file per arm and session, named as the study's
sessions: ``{arm}/demo.log``, ``{arm}/familiarisation_1.log`` .., ``{arm}/assisted_1.log``
.. (candump ``.log``, Vector ``.blf`` or ``.asc``). The sessions' sEMG (CSV or C3D) goes
beside them under ``emg/{arm}/`` (``exoadapt.subjects.recorded_physiology``).
When such a folder exists, the workflow decodes these files (``exoadapt.control.recorded``)
instead of running the twin: the demonstration becomes the elbow table the adaptation
reads, and each trial a table of the motor's replies with the command in force, whose
tracking error is the commanded position against the measured one.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd

from exoadapt.control.device import Device
from exoadapt.control.recorded import read_recorded_session
from exoadapt.errors import InputError
from exoadapt.io import atomic_path, atomic_write_json
from exoadapt.timeseries import uniform_grid

RECORDING_SUFFIXES = (".log", ".blf", ".asc")
RECORDED_TABLE = "recorded.parquet"


def recorded_folder(root: Path, subject: str, task: str) -> Path | None:
    folder = Path(root) / subject / task
    return folder if folder.is_dir() else None


def one_file(folder: Path, stem: str, suffixes: tuple[str, ...], what: str) -> Path:
    """The one file ``folder/stem<suffix>`` among ``suffixes``: none or several is an
    InputError naming the folder and the names it looked for."""
    found = [folder / f"{stem}{suffix}" for suffix in suffixes]
    found = [path for path in found if path.is_file()]
    if not found:
        names = " or ".join(f"{stem}{s}" for s in suffixes)
        raise InputError(folder, f"no {what} of this session: expected {names}")
    if len(found) > 1:
        raise InputError(folder, f"several {what}s of one session: {[p.name for p in found]}")
    return found[0]


def recording(folder: Path, arm: str, label: str) -> Path:
    """The one recording of session ``label`` of ``arm`` in ``folder``."""
    return one_file(folder, f"{arm}/{label}", RECORDING_SUFFIXES, "recording")


def import_session(path: Path, device: Device, out: Path) -> pd.DataFrame:
    """Decode one recording into ``out/recorded.parquet`` and ``out/summary.json``."""
    session = read_recorded_session(path, device)
    replies = session.replies
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / RECORDED_TABLE) as temporary:
        replies.to_parquet(temporary, index=False)
    atomic_write_json(
        out / "summary.json",
        {
            "stop_reason": "recorded",
            "stop_message": f"decoded from {path.name}",
            "stop_time_s": float(replies["t"].iloc[-1]),
            "source": str(path),
            "source_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "replies": int(session.counts.replies),
            "commands": int(session.counts.commands),
        },
    )
    return replies


def elbow_table_on_grid(
    samples: dict[str, tuple[np.ndarray, np.ndarray]], rate_hz: float
) -> pd.DataFrame:
    """An elbow table (``exoadapt.retarget.contract``) at ``rate_hz`` from each arm's
    measured (t s, q rad): resampled on one grid over the span every arm covers, the
    velocity its central difference, an arm not measured NaN, t from 0."""
    start = max(float(t[0]) for t, _ in samples.values())
    end = min(float(t[-1]) for t, _ in samples.values())
    if not end > start:
        raise ValueError("the arms' recordings do not overlap in time")
    grid = uniform_grid(start, end, rate_hz)
    columns: dict[str, np.ndarray] = {"t": grid - start}
    for side in ("right", "left"):
        if side in samples:
            q = np.interp(grid, *samples[side])
            columns[f"elbow_{side}_rad"] = q
            columns[f"elbow_{side}_velocity_rad_s"] = np.gradient(q, 1 / rate_hz)
        else:
            columns[f"elbow_{side}_rad"] = np.full_like(grid, np.nan)
            columns[f"elbow_{side}_velocity_rad_s"] = np.full_like(grid, np.nan)
    columns["fit_error_mm"] = np.zeros_like(grid)  # measured by the motor's encoder
    return pd.DataFrame(columns)


def recorded_demonstration(replies: dict[str, pd.DataFrame], rate_hz: float) -> pd.DataFrame:
    """The recorded demonstrations as one elbow table at ``rate_hz``: the motor's measured
    angle on the recording's own clock."""
    return elbow_table_on_grid(
        {
            arm: (table["timestamp"].to_numpy(float), table["q"].to_numpy(float))
            for arm, table in replies.items()
        },
        rate_hz,
    )


def unit_recordings(folder: Path | None, arms: tuple[str, ...], labels: list[str]) -> list[str]:
    """The recording files a rule needs for ``labels`` of a recorded unit (none when the
    unit is not recorded). A session with no file is listed under its ``.log`` name, so
    that Snakemake names the missing input."""
    if folder is None:
        return []
    needed = []
    for arm in arms:
        for label in labels:
            files = [folder / arm / f"{label}{suffix}" for suffix in RECORDING_SUFFIXES]
            existing = [str(path) for path in files if path.is_file()]
            needed += existing or [str(files[0])]
    return needed
