"""File writing that never leaves a partial output behind, and reading .npz archives
without unpickling."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from exoadapt.errors import InputError

# Mode of published outputs: mkstemp makes its temporaries private (0600).
OUTPUT_MODE = 0o644


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; it replaces ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(handle)
    temporary_path = Path(temporary)
    try:
        yield temporary_path
        os.chmod(temporary_path, OUTPUT_MODE)
        os.replace(temporary_path, path)
    finally:
        temporary_path.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def without_non_finite(value: Any) -> Any:
    """``value`` (nested dicts, lists, tuples) with every NaN or infinite float as None: JSON
    has no NaN, and an undefined number (an interval of one unit, a reading that
    triangulated nothing) is written as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: without_non_finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [without_non_finite(item) for item in value]
    return value


def atomic_write_json(path: str | Path, document: Any) -> None:
    atomic_write_text(path, json.dumps(document, indent=2, sort_keys=False) + "\n")


def atomic_write_with(path: str | Path, write: Callable[[Path], None]) -> None:
    """Let ``write`` fill a temporary file (e.g. ``lambda p: frame.to_csv(p)``), then publish it."""
    with atomic_path(path) as temporary:
        write(temporary)


# A fixed timestamp for archive members, so that the same arrays give the same bytes.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_npz(path: str | Path, arrays: dict[str, Any], compress: bool = True) -> None:
    """Write arrays as an .npz (readable by ``numpy.load``) with reproducible bytes.

    ``numpy.savez`` stamps each member with the current time; this writer does not. Object
    arrays are refused: an .npz of ours never needs unpickling to read.
    """
    import zipfile

    import numpy as np

    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with (
        atomic_path(path) as temporary,
        zipfile.ZipFile(temporary, "w", compression=compression) as archive,
    ):
        for name, value in arrays.items():
            array = np.asarray(value)
            if array.dtype.hasobject:
                raise TypeError(f"{path}: array {name!r} has object dtype; refusing to pickle")
            member = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            member.compress_type = compression
            with archive.open(member, "w", force_zip64=True) as handle:
                np.lib.format.write_array(handle, array, allow_pickle=False)


def load_npz_arrays(path: str | Path, keys: Collection[str] | None = None) -> dict[str, Any]:
    """The arrays of an .npz archive (only those named in ``keys``, if given), read with
    ``allow_pickle=False``.

    Anything wrong is an InputError naming the file: missing, empty, not an .npz archive,
    or a member that cannot be read: "pickled/object array" when the member's header says
    its dtype holds Python objects, otherwise "unreadable member NAME".
    """
    import numpy as np

    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except OSError as error:
        raise InputError(path, f"cannot read the file ({error})") from None
    if path.is_dir():
        raise InputError(path, "is a directory, not an .npz file")
    if size == 0:
        raise InputError(path, "file is empty")
    try:
        archive = np.load(path, allow_pickle=False)
    except Exception as error:  # zipfile, zlib, numpy header and OS errors alike
        if _npy_has_objects(path):
            raise InputError(
                path, "a single pickled/object array, not an .npz archive: never unpickled"
            ) from None
        raise InputError(path, f"not a readable .npz file ({error})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise InputError(path, "not an .npz archive (a single .npy array)")
    arrays: dict[str, Any] = {}
    with archive:
        names = archive.zip.namelist()
        for name in archive.files:
            if keys is not None and name not in keys:
                continue
            member = name if name in names else f"{name}.npy"
            try:
                value = archive[name]
            except Exception as error:
                if _member_has_objects(archive.zip, member):
                    raise InputError(
                        path, "holds a pickled/object array: refused, never unpickled", name
                    ) from None
                raise InputError(path, f"unreadable member {name} ({error})", name) from None
            if not isinstance(value, np.ndarray):  # numpy returns raw bytes for a non-.npy
                raise InputError(path, f"unreadable member {name} (not a .npy array)", name)
            arrays[name] = value
    return arrays


def _npy_header_has_objects(handle: Any) -> bool:
    import numpy as np

    try:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            _, _, dtype = np.lib.format.read_array_header_1_0(handle)
        else:  # 2.0 and 3.0 share the layout; 3.0 only allows UTF-8 field names
            _, _, dtype = np.lib.format.read_array_header_2_0(handle)
        return bool(dtype.hasobject)
    except Exception:
        return False


def _member_has_objects(archive: Any, member: str) -> bool:
    try:
        with archive.open(member) as handle:
            return _npy_header_has_objects(handle)
    except Exception:
        return False


def _npy_has_objects(path: Path) -> bool:
    try:
        with open(path, "rb") as handle:
            return _npy_header_has_objects(handle)
    except Exception:
        return False
