"""The MotionClip contract: results/motion/{source}/{clip}.npz.

Arrays: ``joints`` (T, 24, 3) float32 in metres, SMPL joint order, canonical SMPL frame
(y up, x the subject's left, z forward); ``fps``; optional ``confidence`` (T, 24) in [0, 1];
optional ground-truth arrays named ``truth_<name>``; ``meta``, a JSON document (ClipMeta).
Read with ``allow_pickle=False``: nothing in a clip needs unpickling.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from exoadapt.errors import InputError
from exoadapt.io import load_npz_arrays, write_npz
from exoadapt.motion.skeleton import JOINT_COUNT, JOINT_NAMES

FORMAT_VERSION = 1
SOURCE_FORMATS = (
    "synthetic", "bvh", "asf_amc", "c3d", "amass", "video", "multiview", "smpl_import",
)  # fmt: skip
NUMERIC_KINDS = "fiu"  # float, signed and unsigned integer dtypes


@dataclass(frozen=True)
class ClipMeta:
    source_format: str
    performer: str
    task: str | None = None
    source_file: str = ""  # portable_path() of the recording
    source_sha256: str = ""
    source_units: str = "m"  # units of the source before conversion to metres
    synthetic: bool = False
    # name -> description (units, convention, columns) of each truth_<name> array
    ground_truth: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)  # reader-specific facts (JSON-able)


@dataclass(frozen=True)
class MotionClip:
    joints: np.ndarray  # (T, 24, 3) float32, m
    fps: float
    meta: ClipMeta
    confidence: np.ndarray | None = None  # (T, 24) float32 in [0, 1]
    truth: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def frame_count(self) -> int:
        return int(self.joints.shape[0])

    @property
    def duration_s(self) -> float:
        return self.frame_count / self.fps

    def times(self) -> np.ndarray:
        return np.arange(self.frame_count) / self.fps


def portable_path(path: str | Path) -> str:
    """A source path as recorded in metadata: relative to the repository when inside it, so
    that the same recording gives the same clip file on any checkout."""
    from exoadapt.paths import REPO_ROOT

    resolved = Path(path).resolve()
    return str(resolved.relative_to(REPO_ROOT)) if resolved.is_relative_to(REPO_ROOT) else str(path)


def sha256_of(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_clip(clip: MotionClip, source: str | Path) -> None:
    """The contract's rules; raises InputError naming ``source`` and the array."""
    joints = np.asarray(clip.joints)
    if joints.dtype.kind not in NUMERIC_KINDS:
        raise InputError(source, f"joints must be numbers, got dtype {joints.dtype}", "joints")
    if joints.ndim != 3 or joints.shape[1:] != (JOINT_COUNT, 3):
        raise InputError(
            source, f"joints must be (T, {JOINT_COUNT}, 3), got {joints.shape}", "joints"
        )
    if joints.shape[0] < 2:
        raise InputError(source, f"a clip needs at least 2 frames, got {joints.shape[0]}", "joints")
    if not (np.isfinite(clip.fps) and clip.fps > 0):
        raise InputError(source, f"frame rate must be a positive number, got {clip.fps}", "fps")
    if clip.meta.source_format not in SOURCE_FORMATS:
        raise InputError(
            source, f"unknown source format {clip.meta.source_format!r}", "meta.source_format"
        )
    unknown = ~np.isfinite(joints).all(axis=2)
    if clip.confidence is not None:
        confidence = np.asarray(clip.confidence)
        if confidence.dtype.kind not in NUMERIC_KINDS:
            raise InputError(
                source, f"confidence must be numbers, got dtype {confidence.dtype}", "confidence"
            )
        if confidence.shape != joints.shape[:2]:
            raise InputError(
                source,
                f"confidence must be {joints.shape[:2]}, got {confidence.shape}",
                "confidence",
            )
        if not np.all((confidence >= 0) & (confidence <= 1)):
            raise InputError(source, "confidence must lie in [0, 1]", "confidence")
        if np.any(unknown & (confidence > 0)):
            frame, joint = (int(i) for i in np.argwhere(unknown & (confidence > 0))[0])
            raise InputError(
                source,
                f"non-finite joint with non-zero confidence at frame {frame} "
                f"({JOINT_NAMES[joint]})",
                "joints",
            )
    elif unknown.any():
        frame = int(np.argwhere(unknown.any(axis=1))[0, 0])
        raise InputError(
            source,
            f"non-finite joint position at frame {frame} (and no confidence to mark it missing)",
            "joints",
        )
    for name, values in clip.truth.items():
        values = np.asarray(values)
        key = f"truth_{name}"
        if values.dtype.kind not in NUMERIC_KINDS or values.ndim == 0:
            raise InputError(
                source,
                f"ground truth must be a numeric array with a frame axis, got dtype "
                f"{values.dtype} and shape {values.shape}",
                key,
            )
        if values.shape[0] != joints.shape[0]:
            raise InputError(
                source,
                f"ground truth has {values.shape[0]} frames, joints {joints.shape[0]}",
                key,
            )
        finite = np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)
        if not finite.all():
            frame = int(np.flatnonzero(~finite)[0])
            raise InputError(source, f"non-finite ground truth value at frame {frame}", key)
        if name not in clip.meta.ground_truth:
            raise InputError(source, "ground truth array without a description in meta", key)


def write_clip(clip: MotionClip, path: str | Path) -> None:
    check_clip(clip, path)
    meta = {"format_version": FORMAT_VERSION, **asdict(clip.meta)}
    arrays: dict[str, Any] = {
        "joints": clip.joints.astype(np.float32),
        "fps": np.float64(clip.fps),
        "meta": np.array(json.dumps(meta, sort_keys=True)),
    }
    if clip.confidence is not None:
        arrays["confidence"] = clip.confidence.astype(np.float32)
    for name, values in clip.truth.items():
        arrays[f"truth_{name}"] = np.asarray(values, dtype=np.float32)
    write_npz(path, arrays)


# ClipMeta field -> the JSON types it may hold.
_META_TYPES: dict[str, tuple[type, ...]] = {
    "source_format": (str,),
    "performer": (str,),
    "task": (str, type(None)),
    "source_file": (str,),
    "source_sha256": (str,),
    "source_units": (str,),
    "synthetic": (bool,),
    "ground_truth": (dict,),
    "notes": (list,),
    "extra": (dict,),
}


def _read_meta(path: Path, value: np.ndarray) -> ClipMeta:
    if value.dtype.kind != "U" or value.ndim != 0:
        raise InputError(
            path, f"must be one JSON string, got dtype {value.dtype} shape {value.shape}", "meta"
        )
    try:
        document = json.loads(str(value))
    except (ValueError, RecursionError) as error:
        raise InputError(path, f"meta is not JSON: {error}", "meta") from None
    if not isinstance(document, dict):
        raise InputError(path, f"meta must be a JSON object, got {type(document).__name__}", "meta")
    version = document.pop("format_version", None)
    if type(version) is not int or version != FORMAT_VERSION:
        raise InputError(path, f"format version {version!r}, expected {FORMAT_VERSION}", "meta")
    for name, entry in document.items():
        types = _META_TYPES.get(name)
        if types is None:
            raise InputError(path, f"unknown meta field {name!r}", "meta")
        if not isinstance(entry, types):
            raise InputError(
                path, f"meta field {name!r} has the wrong type ({type(entry).__name__})", "meta"
            )
    described = document.get("ground_truth", {})
    if not all(isinstance(text, str) for text in described.values()):
        raise InputError(path, "meta ground_truth descriptions must be strings", "meta")
    if not all(isinstance(note, str) for note in document.get("notes", ())):
        raise InputError(path, "meta notes must be strings", "meta")
    document["notes"] = tuple(document.get("notes", ()))
    try:
        return ClipMeta(**document)
    except TypeError as error:
        raise InputError(path, f"meta does not match ClipMeta: {error}", "meta") from None


def _numeric(path: Path, name: str, value: np.ndarray) -> np.ndarray:
    if value.dtype.kind not in NUMERIC_KINDS:
        raise InputError(path, f"must be numbers, got dtype {value.dtype}", name)
    return value


def read_clip(path: str | Path) -> MotionClip:
    """Read and check a clip; anything wrong is an InputError naming the file."""
    path = Path(path)
    arrays = load_npz_arrays(path)
    for name in ("joints", "fps", "meta"):
        if name not in arrays:
            raise InputError(path, "required array is missing", name)
    meta = _read_meta(path, arrays["meta"])
    fps = _numeric(path, "fps", arrays["fps"])
    if fps.size != 1:
        raise InputError(path, f"must be one number, got shape {fps.shape}", "fps")
    confidence = arrays.get("confidence")
    truth = {}
    for name, values in arrays.items():
        if name.startswith("truth_"):
            truth[name.removeprefix("truth_")] = _numeric(path, name, values)
    clip = MotionClip(
        joints=_numeric(path, "joints", arrays["joints"]).astype(np.float32, copy=False),
        fps=float(fps.reshape(())),
        meta=meta,
        confidence=None if confidence is None else _numeric(path, "confidence", confidence),
        truth=truth,
    )
    check_clip(clip, path)
    return clip


def read_clip_meta(path: str | Path) -> ClipMeta:
    """A clip's metadata alone (its task, performer, arms), without loading the joints."""
    path = Path(path)
    arrays = load_npz_arrays(path, keys=("meta",))
    if "meta" not in arrays:
        raise InputError(path, "required array is missing", "meta")
    return _read_meta(path, arrays["meta"])
