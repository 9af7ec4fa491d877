"""The retargeting contract: results/retarget/{source}/{clip}.npz and .parquet.

The .npz holds the full ``qpos`` per frame of the clip's retargeting model (its MJCF too),
the per-frame fit error (mm) and the frame rate; the .parquet the table the dataset stage
reads: t (s, at the dataset rate), elbow angle (rad) and velocity (rad/s) per arm, and the
fit error (mm) interpolated onto that grid. Written atomically with reproducible bytes;
read without unpickling and validated.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from exoadapt.errors import InputError
from exoadapt.io import atomic_path, load_npz_arrays, write_npz

if TYPE_CHECKING:  # the retargeting pipeline (MuJoCo, IK) is heavy to import for a reader
    from exoadapt.retarget.pipeline import Retargeted

SIDES = ("right", "left")  # the arms, in the elbow table's column order

TABLE_COLUMNS = (
    "t",
    "elbow_right_rad",
    "elbow_right_velocity_rad_s",
    "elbow_left_rad",
    "elbow_left_velocity_rad_s",
    "fit_error_mm",
)


def elbow_table_of(t: np.ndarray, q: np.ndarray, dq: np.ndarray | None = None) -> pd.DataFrame:
    """An elbow table of one motion done by both arms (a replay, a test's motion): ``dq``
    the gradient of ``q`` over ``t`` unless given, no fit error."""
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    dq = np.gradient(q, t) if dq is None else np.asarray(dq, dtype=float)
    columns = {"t": t}
    for side in SIDES:
        columns[f"elbow_{side}_rad"] = q
        columns[f"elbow_{side}_velocity_rad_s"] = dq
    columns["fit_error_mm"] = np.zeros_like(t)
    return pd.DataFrame(columns)[list(TABLE_COLUMNS)]


def elbow_table(result: Retargeted) -> pd.DataFrame:
    frames = np.arange(len(result.fit_error_mm)) / result.fps
    columns = {"t": result.times_s}
    for column, side in enumerate(SIDES):
        columns[f"elbow_{side}_rad"] = result.elbow_rad[:, column]
        columns[f"elbow_{side}_velocity_rad_s"] = result.elbow_velocity_rad_s[:, column]
    columns["fit_error_mm"] = np.interp(result.times_s, frames, result.fit_error_mm)
    return pd.DataFrame(columns)[list(TABLE_COLUMNS)]


def write_retargeted(result: Retargeted, npz_path: str | Path, table_path: str | Path) -> None:
    if result.qpos.shape[0] != result.fit_error_mm.shape[0]:
        raise ValueError("qpos and fit_error_mm must have one row per frame")
    write_npz(
        npz_path,
        {
            "qpos": result.qpos.astype(np.float32),
            "fit_error_mm": result.fit_error_mm.astype(np.float32),
            "fps": np.float64(result.fps),
            "meta": np.array(json.dumps({"joint_names": list(result.joint_names)})),
            "model_xml": np.array(result.model_xml),
        },
    )
    with atomic_path(table_path) as temporary:
        elbow_table(result).to_parquet(temporary, index=False, engine="pyarrow")


def read_elbow_table(path: str | Path) -> pd.DataFrame:
    try:
        table = pd.read_parquet(path, engine="pyarrow")
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except Exception as error:  # pyarrow's errors for truncated or foreign files vary
        raise InputError(path, f"not a readable Parquet table ({error})") from None
    missing = [column for column in TABLE_COLUMNS if column not in table.columns]
    if missing:
        raise InputError(path, f"missing columns {missing}")
    if len(table) < 2 or not np.all(np.diff(table["t"].to_numpy()) > 0):
        raise InputError(path, "t must increase over at least 2 rows", "t")
    return table


def read_qpos(path: str | Path) -> tuple[np.ndarray, np.ndarray, float, tuple[str, ...]]:
    """(qpos (T, nq), fit error (T,) mm, fps, joint names) of a retargeted clip."""
    arrays = load_npz_arrays(path)
    for name in ("qpos", "fit_error_mm", "fps", "meta"):
        if name not in arrays:
            raise InputError(path, "required array is missing", name)
    qpos, fit = arrays["qpos"], arrays["fit_error_mm"]
    if qpos.ndim != 2 or fit.shape != (qpos.shape[0],):
        raise InputError(path, f"qpos {qpos.shape} and fit_error_mm {fit.shape} disagree")
    names = tuple(json.loads(str(arrays["meta"]))["joint_names"])
    return qpos, fit, float(arrays["fps"]), names
