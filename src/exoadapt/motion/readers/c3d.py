"""C3D marker trajectories (read with ezc3d) to SMPL-24 joint centres.

Joint centres are means of named markers (``marker_map``), or, with the default map, which
targets the pyomeca box-lift labels (ISB-style upper-limb set), marker means plus two
documented estimates: the glenohumeral centre below the acromion marker and the hip centres
from the pelvis markers (Harrington et al. 2007). The lab frame is taken to be z-up (as
Vicon and Qualisys write it) and is turned into the canonical y-up frame by a rotation,
then about the vertical to face +z (``complete_canonical``: heading from the hips, else
both shoulders).

ezc3d parses the file in a child process (one per file, about 0.2 s): it can crash
(segmentation fault) or loop forever on a corrupt file, and either becomes an InputError
here. The child hands back only the arrays needed, as an .npz read without unpickling.

Missing samples (NaN, or a negative residual) are rebuilt from markers that move rigidly with
the missing one where there are such markers, otherwise linearly interpolated over at most
``MAX_INTERPOLATED_GAP`` frames; either way those frames get confidence ``GAP_FILLED``. A
longer gap in a required marker is an InputError naming the marker and the frames.
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exoadapt.errors import InputError
from exoadapt.io import load_npz_arrays
from exoadapt.motion.clip import MotionClip
from exoadapt.motion.readers.common import complete_canonical, recording_clip, require_frame_rate
from exoadapt.motion.skeleton import JOINT, JOINT_NAMES
from exoadapt.timeseries import runs

# Confidence of a joint in frames where one of its markers was gap-filled.
GAP_FILLED = 0.5
MAX_INTERPOLATED_GAP = 10  # frames; longer gaps need rigid neighbours
# A marker counts as moving rigidly with another if their distance varies (standard deviation
# over the frames both are seen) by at most this much: skin markers on one segment do.
RIGID_SPREAD_M = 0.002
RIGID_DONORS = 4  # at most this many neighbours rebuild a marker (at least 3)
# The glenohumeral centre lies below the acromion marker: a constant offset along the thorax's
# long axis of this fraction of the acromion-elbow distance (after Rab, Petuskey & Bagley
# 2002, Gait Posture 15:113; the fraction is as recalled, not re-checked against the paper
# here), about 5 cm in an adult.
GLENOHUMERAL_DROP_FRACTION = 0.17

UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "dm": 1e-1, "m": 1.0}
# The child parsing a file gets this long, plus PARSE_SECONDS_PER_MB for each MB of file.
PARSE_TIMEOUT_S = 60.0
PARSE_SECONDS_PER_MB = 2.0
# Lab z-up to canonical y-up: a -90 deg rotation about x, (x, y, z) -> (x, z, -y); det +1.
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

# Default map, for one instrumented arm; the side is found from the geometry.
ARM_MARKERS = {
    "shoulder": ("ACRO_tip",),
    "elbow": ("EPICl", "EPICm"),  # lateral and medial epicondyles
    "wrist": ("STYLr", "STYLu"),  # radial and ulnar styloids
    "hand": ("INDEX", "LASTC", "MEDH", "LATH"),  # metacarpal markers; optional
}
REQUIRED_ARM_PARTS = ("shoulder", "elbow", "wrist")
PELVIS_MARKERS = ("ASISr", "ASISl", "PSISr", "PSISl")
TRUNK_MARKERS = {
    "neck": ("STER", "T1"),  # top of the thorax: manubrium and first thoracic vertebra
    "spine3": ("XIPH", "T10"),  # bottom of the thorax: xiphoid and tenth thoracic vertebra
}


@dataclass
class _Markers:
    """Marker trajectories in metres (n, T, 3), NaN where missing, and their labels."""

    path: Path
    labels: list[str]
    positions: np.ndarray
    first_file_frame: int
    filled: dict[int, np.ndarray] = field(default_factory=dict)  # index -> (T,) bool
    fills: list[dict] = field(default_factory=list)  # what was filled, for meta.extra
    tracks: dict[int, np.ndarray | None] = field(default_factory=dict)  # filled, by index

    def find(self, name: str) -> int | None:
        """Index of a marker by full label or by its name after a ``subject:`` prefix."""
        if name in self.labels:
            return self.labels.index(name)
        matches = [i for i, label in enumerate(self.labels) if label.rsplit(":", 1)[-1] == name]
        if len(matches) > 1:
            raise InputError(
                self.path,
                f"marker name {name!r} is ambiguous: {[self.labels[i] for i in matches]}; "
                "give the full label in marker_map",
            )
        return matches[0] if matches else None

    def frames_text(self, start: int, stop: int) -> str:
        first = self.first_file_frame
        return f"frames {start}-{stop - 1} (file frames {start + first}-{stop - 1 + first})"


def read_c3d(
    path: str | Path,
    *,
    task: str | None = None,
    performer: str = "",
    marker_map: Mapping[str, Sequence[str] | str] | None = None,
) -> MotionClip:
    """Read a z-up C3D file to a MotionClip of SMPL-24 joint centres.

    ``marker_map`` maps SMPL joint names to marker labels (full, or without the subject
    prefix) whose mean is that joint's centre; all its markers are required. Without it the
    default map for the box-lift labels is used.
    """
    path = Path(path)
    declared_frames, first_file_frame = _check_header(path)
    c3d = _load(path)
    rate = _point_rate(c3d, path)
    raw = c3d["points"]
    if raw.ndim != 3 or raw.shape[0] < 3 or raw.shape[1] == 0:
        raise InputError(path, "the file holds no 3D points")
    frames = raw.shape[2]
    if declared_frames is not None and frames < declared_frames:
        raise InputError(
            path,
            f"file is truncated: its header declares {declared_frames} frames, "
            f"only {frames} could be read",
        )
    if frames < 2:
        raise InputError(path, f"a clip needs at least 2 frames, the file has {frames}")
    units = _units(c3d, path)
    labels = _labels(c3d, raw.shape[1])
    positions = np.moveaxis(raw[:3], 0, -1) * UNIT_SCALE[units]  # (n, T, 3) metres
    residuals = c3d.get("residuals")
    missing = ~np.isfinite(positions).all(axis=-1)
    if residuals is not None and residuals.shape[1:] == missing.shape:
        missing |= residuals[0] < 0
    positions[missing] = np.nan
    markers = _Markers(path, labels, positions, first_file_frame)

    notes: list[str] = []
    estimates: dict[str, str] = {}
    if marker_map is None:
        side, side_method = _instrumented_side(markers)
        mapped = {
            f"{side}_{part}": _require(markers, ARM_MARKERS[part], f"{side}_{part}")
            for part in REQUIRED_ARM_PARTS
        }
    else:
        side, side_method = None, None
        mapped = _resolve_map(markers, marker_map)
    _check_arm_lengths(markers, mapped)  # before gap filling, whose tolerances are in metres
    if marker_map is None:
        centres, used = _default_centres(markers, side, mapped, notes, estimates)
    else:
        centres, used = _mapped_centres(markers, mapped)

    known = {name: centre @ Z_UP_TO_Y_UP.T for name, centre in centres.items()}
    _check_up_axis(known, path)
    # Faces +z before completing, so that joints put at rest offsets (the missing arm) point
    # the subject's way.
    joints, confidence = complete_canonical(known, frames, path)
    for name in known:
        filled = np.zeros(frames, dtype=bool)
        for index in used[name]:
            if index in markers.filled:
                filled |= markers.filled[index]
        column = confidence[:, JOINT[name]]
        column[filled] = np.minimum(column[filled], GAP_FILLED)
    for name in JOINT_NAMES:
        if name not in known and confidence[0, JOINT[name]] == 0:
            notes.append(f"{name}: not recorded, placed at its rest offset (confidence 0)")

    extra = {
        "units": units,
        "point_rate_hz": rate,
        "frames": frames,
        "lab_up_axis": "+z",
        "markers_per_joint": {name: [labels[i] for i in used[name]] for name in used},
        "joint_estimates": estimates,
        "gap_fills": markers.fills,
    }
    if side is not None:
        extra["instrumented_side"] = side
        extra["instrumented_side_from"] = side_method
    return recording_clip(
        path,
        joints,
        confidence,
        rate,
        source_format="c3d",
        performer=performer,
        task=task,
        source_units=units,
        notes=(
            "no ground truth recorded in the C3D file",
            "lab frame assumed z-up; rotated to y-up by -90 deg about x, then to face +z",
            *notes,
        ),
        extra=extra,
    )


# --- the file ---------------------------------------------------------------------------


def _check_header(path: Path) -> tuple[int | None, int]:
    """Declared frame count (None if unknown) and first frame number, from the raw header.

    ezc3d reads a truncated file silently as a shorter one; the header says what to expect.
    """
    try:
        with open(path, "rb") as handle:
            header = handle.read(512)
            if not header:
                raise InputError(path, "file is empty, not a C3D file")
            if len(header) < 512:
                raise InputError(
                    path, f"truncated or not a C3D file: {len(header)} bytes, short of a header"
                )
            if header[1] != 0x50 or header[0] < 2:
                raise InputError(path, "not a C3D file (its first block is no C3D header)")
            handle.seek((header[0] - 1) * 512)
            parameter_header = handle.read(4)
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except IsADirectoryError:
        raise InputError(path, "is a directory, not a C3D file") from None
    if len(parameter_header) < 4:
        raise InputError(path, "file is truncated before its parameter section")
    # Processor type 86 (MIPS) stores integers big-endian; Intel (84) and DEC (85) little.
    order = ">" if parameter_header[3] == 86 else "<"
    first, last = struct.unpack(order + "HH", header[6:10])
    if last == 0xFFFF or last < first:  # long files keep the count in TRIAL parameters
        return None, first
    return last - first + 1, first


# The parameters read from POINT; LABELS2.. continue LABELS past 255 points.
_POINT_PARAMETERS = ("RATE", "UNITS", "LABELS", *(f"LABELS{i}" for i in range(2, 10)))

# Run in a child process (``python -P -c``): parse argv[1] with ezc3d and write the arrays
# the reader needs to the .npz argv[2]; errors go to stderr with exit status 3. Only numpy
# and ezc3d are imported, so the child needs nothing of this package.
_CHILD = """
import sys
import numpy as np
try:
    import ezc3d
    c3d = ezc3d.c3d(sys.argv[1])
    out = {"points": np.asarray(c3d["data"]["points"], dtype=np.float64)}
    residuals = c3d["data"].get("meta_points", {}).get("residuals")
    if residuals is not None:
        out["residuals"] = np.asarray(residuals, dtype=np.float64)
    header_rate = c3d["header"].get("points", {}).get("frame_rate")
    if header_rate is not None:
        out["header_rate"] = np.float64(header_rate)
    point = c3d["parameters"].get("POINT", {})
    for name in NAMES:
        entry = point.get(name)
        value = entry.get("value") if hasattr(entry, "get") else None
        if value is None:
            continue
        value = np.atleast_1d(np.asarray(value))
        if value.dtype.kind not in "fiub":
            value = np.array([str(item) for item in value.ravel()], dtype=str)
        out["POINT_" + name] = value
    np.savez(sys.argv[2], **out)
except Exception as error:
    sys.stderr.write(f"{type(error).__name__}: {error}")
    sys.exit(3)
"""


def parse_in_child(path: Path, code: str, field: str | None = None) -> dict[str, np.ndarray]:
    """Run ``code`` (``python -P -c code PATH OUT.npz``) in a child process, since ezc3d can
    crash or hang on a corrupt file, and return the arrays it wrote. The child exits with
    status 3 after writing ezc3d's error to stderr. Failures are InputErrors naming
    ``path`` (and ``field``, if given); the timeout grows with the file's size."""
    timeout = PARSE_TIMEOUT_S + PARSE_SECONDS_PER_MB * path.stat().st_size / 1e6
    with tempfile.TemporaryDirectory(prefix="exoadapt_c3d_") as folder:
        output = Path(folder) / "c3d.npz"
        try:
            done = subprocess.run(
                [sys.executable, "-P", "-c", code, os.fspath(path), os.fspath(output)],
                capture_output=True,
                timeout=timeout,
                stdin=subprocess.DEVNULL,
            )
        except subprocess.TimeoutExpired:
            raise InputError(
                path, f"the C3D parser did not finish in {timeout:.0f} s (corrupt file?)", field
            ) from None
        message = done.stderr.decode("utf-8", "replace").strip().splitlines()
        if done.returncode == 3:  # ezc3d raised an error
            detail = message[-1] if message else "no message"
            raise InputError(path, f"not a readable C3D file ({detail})", field)
        if done.returncode != 0 or not output.is_file():
            if done.returncode < 0:
                how = f"was killed by signal {_signal_name(-done.returncode)}"
            else:
                how = f"exited with status {done.returncode}"
            raise InputError(
                path, f"the C3D parser crashed on this file (corrupt file?): it {how}", field
            )
        return load_npz_arrays(output)


def _load(path: Path) -> dict[str, np.ndarray]:
    """ezc3d's reading of the file, from a child process: ``points`` (4, n, T), and where
    present ``residuals`` (1, n, T), ``header_rate`` and ``POINT_<name>`` parameters."""
    arrays = parse_in_child(path, _CHILD.replace("NAMES", repr(_POINT_PARAMETERS)))
    if "points" not in arrays:
        raise InputError(path, "the C3D parser gave no points")
    return arrays


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return str(number)


def _parameter(c3d: Mapping[str, np.ndarray], name: str) -> list | None:
    value = c3d.get(f"POINT_{name}")
    return None if value is None else list(value.ravel())


def _point_rate(c3d: Mapping[str, np.ndarray], path: Path) -> float:
    value = _parameter(c3d, "RATE")
    if value:
        try:
            rate = float(value[0])
        except ValueError:
            rate = None
        return require_frame_rate(rate, path, "POINT:RATE")
    header_rate = c3d.get("header_rate")
    return require_frame_rate(
        None if header_rate is None else float(header_rate), path, "POINT:RATE"
    )


def _units(c3d: Mapping[str, np.ndarray], path: Path) -> str:
    value = _parameter(c3d, "UNITS")
    if not value or not str(value[0]).strip():
        raise InputError(path, "the marker units are not given", "POINT:UNITS")
    units = str(value[0]).strip().lower()
    if units not in UNIT_SCALE:
        raise InputError(path, f"unknown marker units {value[0]!r}", "POINT:UNITS")
    return units


def _labels(c3d: Mapping[str, np.ndarray], count: int) -> list[str]:
    labels: list[str] = []
    for name in _POINT_PARAMETERS[2:]:
        labels += [str(label).strip() for label in _parameter(c3d, name) or []]
    labels = labels[:count]
    return labels + [f"point{i}" for i in range(len(labels), count)]


# --- joint centres ----------------------------------------------------------------------


def _resolve_map(
    markers: _Markers, marker_map: Mapping[str, Sequence[str] | str]
) -> dict[str, list[int]]:
    mapped = {}
    for joint, names in marker_map.items():
        if joint not in JOINT:
            raise InputError(markers.path, f"{joint!r} is not an SMPL joint name", "marker_map")
        names = [names] if isinstance(names, str) else list(names)
        if not names:
            raise InputError(markers.path, f"no markers given for {joint}", "marker_map")
        mapped[joint] = _require(markers, names, joint)
    return mapped


def _mapped_centres(
    markers: _Markers, mapped: Mapping[str, list[int]]
) -> tuple[dict[str, np.ndarray], dict[str, list[int]]]:
    centres = {
        joint: np.mean([_filled(markers, i, required=True) for i in indices], axis=0)
        for joint, indices in mapped.items()
    }
    return centres, dict(mapped)


def _default_centres(
    markers: _Markers,
    side: str,
    arm: Mapping[str, list[int]],
    notes: list[str],
    estimates: dict[str, str],
) -> tuple[dict[str, np.ndarray], dict[str, list[int]]]:
    centres, used = _mapped_centres(markers, arm)
    optional = {f"{side}_hand": ARM_MARKERS["hand"], **TRUNK_MARKERS, "pelvis": PELVIS_MARKERS}
    for joint, names in optional.items():
        indices = [markers.find(name) for name in names]
        if None in indices:
            continue
        tracks = [_filled(markers, i, required=False) for i in indices]
        if any(track is None for track in tracks):
            notes.append(f"{joint}: a marker has a gap too long to fill; joint left out")
            continue
        centres[joint] = np.mean(tracks, axis=0)
        used[joint] = indices

    if "pelvis" in centres:
        hips = _harrington_hips(*(_filled(markers, i, required=True) for i in used["pelvis"]))
        for hip_side, values in hips.items():
            centres[f"{hip_side}_hip"] = values
            used[f"{hip_side}_hip"] = used["pelvis"]
            estimates[f"{hip_side}_hip"] = (
                "Harrington et al. 2007 regression on pelvis width and depth (ASIS/PSIS)"
            )
        estimates["pelvis"] = "mean of ASIS and PSIS markers"

    shoulder = f"{side}_shoulder"
    acromion = centres[shoulder]
    drop = GLENOHUMERAL_DROP_FRACTION * float(
        np.median(np.linalg.norm(centres[f"{side}_elbow"] - acromion, axis=-1))
    )
    if "neck" in centres and "spine3" in centres:
        axis = centres["neck"] - centres["spine3"]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        along = "the thorax's long axis (XIPH/T10 to STER/T1 midpoints)"
    else:
        axis = np.broadcast_to(np.array([0.0, 0.0, 1.0]), acromion.shape)
        along = "the lab vertical"
    centres[shoulder] = acromion - drop * axis
    estimates[shoulder] = (
        f"glenohumeral centre {drop * 1000:.0f} mm ({GLENOHUMERAL_DROP_FRACTION:.0%} of the "
        f"median acromion-elbow distance) below ACRO_tip along {along} (after Rab et al. 2002)"
    )
    notes.append(
        f"{shoulder}: ACRO_tip lies on the skin above the joint; the centre is estimated "
        f"{drop * 1000:.0f} mm below it; pass marker_map to use ACRO_tip itself"
    )
    return centres, used


def _require(markers: _Markers, names: Sequence[str], joint: str) -> list[int]:
    indices = [markers.find(name) for name in names]
    absent = [name for name, index in zip(names, indices, strict=True) if index is None]
    if absent:
        raise InputError(
            markers.path,
            f"required marker(s) {', '.join(absent)} (for {joint}) not in the file",
            "POINT:LABELS",
        )
    return [int(index) for index in indices]


def _instrumented_side(markers: _Markers) -> tuple[str, str]:
    """Which arm carries the arm markers: the side of the acromion off the body's midline.

    The subject's right comes from the thorax (forward x up, forward from T1 to STER) and
    from the ASISr/ASISl labels; if both exist they must agree, else the lab frame is
    mirrored (left-handed) or the pelvis labels are swapped.
    """
    acromion = markers.positions[_require(markers, ARM_MARKERS["shoulder"], "the shoulder")[0]]
    thorax = [markers.find(name) for name in ("STER", "T1", "XIPH", "T10")]
    pelvis = [markers.find(name) for name in PELVIS_MARKERS]
    p = markers.positions
    sides: dict[str, float] = {}
    with np.errstate(invalid="ignore"):
        if None not in thorax:
            ster, t1, xiph, t10 = (p[i] for i in thorax)
            right = np.cross(ster - t1, (ster + t1) / 2 - (xiph + t10) / 2)
            sides["thorax"] = np.nanmedian(np.sum((acromion - (ster + t1) / 2) * right, -1))
        if None not in pelvis:
            asis_r, asis_l = p[pelvis[0]], p[pelvis[1]]
            across = asis_r - asis_l
            sides["pelvis"] = np.nanmedian(np.sum((acromion - (asis_r + asis_l) / 2) * across, -1))
            if "thorax" in sides:
                agree = np.nanmedian(np.sum(across * right, axis=-1))
                if not agree > 0:
                    raise InputError(
                        markers.path,
                        "ASISr/ASISl lie on the wrong sides of the thorax: mirrored "
                        "(left-handed) lab frame or swapped pelvis labels",
                    )
    if not sides:
        raise InputError(
            markers.path,
            "cannot tell which arm is instrumented (no STER/T1/XIPH/T10 or ASIS/PSIS "
            "markers); pass marker_map naming the SMPL joints",
        )
    method, lateral = next(iter(sides.items()))
    if not np.isfinite(lateral) or lateral == 0:
        raise InputError(markers.path, "cannot tell which arm is instrumented (markers unseen)")
    described = {
        "thorax": "geometry: acromion side of the STER/T1 midline in the thorax frame",
        "pelvis": "acromion side of the pelvis midline, right given by the ASISr/ASISl labels",
    }
    return ("right" if lateral > 0 else "left"), described[method]


def _harrington_hips(
    asis_r: np.ndarray, asis_l: np.ndarray, psis_r: np.ndarray, psis_l: np.ndarray
) -> dict[str, np.ndarray]:
    """Hip joint centres (Harrington et al. 2007, J Biomech 40:595), metres.

    Pelvis frame: origin mid-ASIS, z to the right ASIS, x anterior, y up; with PW the
    inter-ASIS width and PD the mid-ASIS to mid-PSIS depth (medians over the clip), the
    right hip is at x = -0.24 PD - 9.9 mm, y = -0.30 PW - 10.9 mm, z = 0.33 PW + 7.3 mm.
    """
    origin = (asis_r + asis_l) / 2
    back = (psis_r + psis_l) / 2
    width = float(np.median(np.linalg.norm(asis_r - asis_l, axis=-1)))
    depth = float(np.median(np.linalg.norm(origin - back, axis=-1)))
    z = asis_r - asis_l
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = origin - back
    x -= np.sum(x * z, axis=-1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    ap, si, ml = -0.24 * depth - 0.0099, -0.30 * width - 0.0109, 0.33 * width + 0.0073
    return {
        "right": origin + ap * x + si * y + ml * z,
        "left": origin + ap * x + si * y - ml * z,
    }


# --- gaps -------------------------------------------------------------------------------


def _filled(markers: _Markers, index: int, *, required: bool) -> np.ndarray | None:
    """The marker's trajectory with its gaps filled, or None (or an InputError if required)."""
    if markers.tracks.get(index) is not None:
        return markers.tracks[index]
    track = _fill(markers, index, required=required)  # a failure is re-raised if required
    markers.tracks[index] = track
    return track


def _fill(markers: _Markers, index: int, *, required: bool) -> np.ndarray | None:
    positions = markers.positions
    label = markers.labels[index]
    missing = np.isnan(positions[index, :, 0])
    if not missing.any():
        return positions[index]
    if missing.all():
        if required:
            raise InputError(markers.path, f"marker {label} is never seen", label)
        return None
    track = positions[index].copy()
    donors = _rigid_partners(positions, index)
    visible = np.flatnonzero(~missing)
    fills = []
    for start, stop in runs(missing):
        rebuilt = _rigid_fill(positions, index, donors, start, stop)
        if rebuilt is not None:
            track[start:stop] = rebuilt[0]
            method = "rigid, from " + ", ".join(markers.labels[d] for d in rebuilt[1])
        elif stop - start <= MAX_INTERPOLATED_GAP:
            frames = np.arange(start, stop)
            for axis in range(3):  # edges hold the nearest seen value
                track[start:stop, axis] = np.interp(
                    frames, visible, positions[index, visible, axis]
                )
            method = "linear"
        else:
            if required:
                raise InputError(
                    markers.path,
                    f"marker {label} is missing for {stop - start} consecutive frames, "
                    f"{markers.frames_text(start, stop)}: longer than {MAX_INTERPOLATED_GAP} "
                    "frames and no markers moving rigidly with it to rebuild it from",
                    label,
                )
            return None
        fills.append({"marker": label, "frames": [int(start), int(stop - 1)], "method": method})
    markers.fills += fills
    markers.filled[index] = missing
    return track


def _rigid_partners(positions: np.ndarray, target: int) -> list[int]:
    """Markers whose distance to ``target`` stays within RIGID_SPREAD_M, most rigid first."""
    seen = ~np.isnan(positions[..., 0])
    need = max(10, int(seen[target].sum()) // 2)
    spreads = []
    for other in range(positions.shape[0]):
        both = seen[target] & seen[other]
        if other == target or both.sum() < need:
            continue
        spread = float(
            np.std(np.linalg.norm(positions[other, both] - positions[target, both], axis=-1))
        )
        if spread <= RIGID_SPREAD_M:
            spreads.append((spread, other))
    return [other for _, other in sorted(spreads)]


def _rigid_fill(
    positions: np.ndarray, target: int, partners: list[int], start: int, stop: int
) -> tuple[np.ndarray, list[int]] | None:
    """Rebuild frames start..stop-1 of ``target`` from rigid partners seen throughout.

    Each partner set is fitted (Kabsch) from the nearest frame before and after the gap at
    which everything is seen; the two estimates are blended linearly across the gap.
    """
    seen = ~np.isnan(positions[..., 0])
    donors = [d for d in partners if seen[d, start:stop].all()][:RIGID_DONORS]
    if len(donors) < 3:
        return None
    complete = seen[target] & seen[donors].all(axis=0)
    before = np.flatnonzero(complete[:start])
    after = np.flatnonzero(complete[stop:]) + stop
    references = [int(f) for f in (before[-1:].tolist() + after[:1].tolist())]
    if not references:
        return None
    current = positions[donors, start:stop].transpose(1, 0, 2)  # (L, k, 3)
    estimates = []
    for reference in references:
        shape = positions[donors, reference]
        if np.linalg.svd(shape - shape.mean(axis=0), compute_uv=False)[1] < 0.005:
            return None  # partners (nearly) on a line: no rotation about it is observable
        estimates.append(_kabsch_apply(shape, current, positions[target, reference]))
    if len(estimates) == 1:
        return estimates[0], donors
    weight = ((np.arange(start, stop) - references[0]) / (references[1] - references[0]))[:, None]
    return (1 - weight) * estimates[0] + weight * estimates[1], donors


def _kabsch_apply(shape: np.ndarray, current: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Move ``point`` with the rigid motion taking ``shape`` (k, 3) to each ``current``."""
    centre = shape.mean(axis=0)
    centres = current.mean(axis=1)  # (L, 3)
    covariance = np.einsum("ki,lkj->lij", shape - centre, current - centres[:, None])
    u, _, vt = np.linalg.svd(covariance)
    sign = np.sign(np.linalg.det(vt.transpose(0, 2, 1) @ u.transpose(0, 2, 1)))
    fix = np.broadcast_to(np.eye(3), covariance.shape).copy()
    fix[:, 2, 2] = sign
    rotation = vt.transpose(0, 2, 1) @ fix @ u.transpose(0, 2, 1)
    return np.einsum("lij,j->li", rotation, point - centre) + centres


# --- sanity of the frame and the units ----------------------------------------------------


def _check_up_axis(known: Mapping[str, np.ndarray], path: Path) -> None:
    """The trunk must point up (+y after the z-up rotation) in some frame."""
    lower = [known[n] for n in ("pelvis",) if n in known] or [
        known[n] for n in ("left_hip", "right_hip") if n in known
    ]
    upper = [known[n] for n in ("neck", "left_shoulder", "right_shoulder") if n in known]
    if not lower or not upper:
        return
    trunk = np.mean(upper, axis=0) - np.mean(lower, axis=0)
    cosine = trunk[:, 1] / np.linalg.norm(trunk, axis=-1)
    if not np.any(cosine > np.cos(np.radians(45))):
        raise InputError(
            path,
            "the lab frame does not look z-up: the trunk never points within 45 deg of +Z "
            "(this reader expects z-up C3D files)",
        )


def _check_arm_lengths(markers: _Markers, mapped: Mapping[str, list[int]]) -> None:
    """Catch wrong POINT:UNITS: upper arms and forearms are 0.1-0.6 m long.

    Measured on the raw markers (frames where all are seen), before any gap filling.
    """
    centres = {joint: markers.positions[indices].mean(axis=0) for joint, indices in mapped.items()}
    for side in ("left", "right"):
        for proximal, distal in (("shoulder", "elbow"), ("elbow", "wrist")):
            a, b = centres.get(f"{side}_{proximal}"), centres.get(f"{side}_{distal}")
            if a is None or b is None:
                continue
            distances = np.linalg.norm(b - a, axis=-1)
            distances = distances[np.isfinite(distances)]
            if distances.size == 0:
                continue
            length = float(np.median(distances))
            if not 0.1 <= length <= 0.6:
                raise InputError(
                    markers.path,
                    f"{side} {proximal}-{distal} distance is {length:.3g} m, not a human "
                    "arm's: are the marker units (POINT:UNITS) right?",
                    "POINT:UNITS",
                )
