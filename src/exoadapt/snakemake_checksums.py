"""Snakemake's record of a finished job, with each input checksummed once (the Snakefile
calls ``checksum_inputs_once`` in the main snakemake process).

When a job ends, Snakemake 9 writes a metadata record for each of its outputs holding the
sha256 of each of its inputs (``PersistenceBase.finished``; the checksums let a later run
see that an input with a newer time is the same file). It computes them inside the loop
over outputs, so a job with N outputs and M inputs hashes M files N times. The dataset job
(1784 input files, 83 outputs) spent about 30 s doing that in the main process, with
neither core running a job; each synthetic retargeting job (45 inputs, 84 outputs) about a
second.

Within one ``finished`` call the inputs do not change (their job has ended and nothing
writes them), so the first checksum of each stands for the rest: the records are the same,
each input is hashed once. Any other checksum Snakemake takes is left as it is.
"""

from __future__ import annotations

import contextvars
from typing import Any

_MARK = "_exoadapt_once"
# (file, threshold) -> checksum, while one job's record is being written; None otherwise.
_RECORDING: contextvars.ContextVar[dict[tuple[str, Any], Any] | None] = contextvars.ContextVar(
    "exoadapt_recording_checksums", default=None
)


def checksum_inputs_once(persistence_class: Any = None, file_class: Any = None) -> bool:
    """Make ``persistence_class.finished`` (default: Snakemake's ``PersistenceBase``) hash
    each file once per call, through ``file_class.checksum`` (default: ``_IOFile``'s).
    Returns False, changing nothing, if either method is missing (another Snakemake) or
    the classes were patched already."""
    if persistence_class is None:
        from snakemake.persistence import PersistenceBase as persistence_class
    if file_class is None:
        from snakemake.io import _IOFile as file_class
    finished = getattr(persistence_class, "finished", None)
    checksum = getattr(file_class, "checksum", None)
    if finished is None or checksum is None or getattr(finished, _MARK, False):
        return False

    async def finished_once(self: Any, job: Any) -> None:
        token = _RECORDING.set({})
        try:
            await finished(self, job)
        finally:
            _RECORDING.reset(token)

    async def checksum_once(
        self: Any, threshold: Any = None, force: bool = False, algorithm: Any = None
    ) -> Any:
        recording = _RECORDING.get()
        if recording is None or force or algorithm is not None:
            return await checksum(self, threshold, force, algorithm)
        key = (str(self), threshold)
        if key not in recording:
            recording[key] = await checksum(self, threshold, force, algorithm)
        return recording[key]

    setattr(finished_once, _MARK, True)
    setattr(checksum_once, _MARK, True)
    persistence_class.finished = finished_once
    file_class.checksum = checksum_once
    return True
