"""A finished job's record hashes each input once (exoadapt.snakemake_checksums)."""

from __future__ import annotations

import asyncio

from exoadapt.snakemake_checksums import checksum_inputs_once


def _classes():
    """The parts of Snakemake's PersistenceBase and _IOFile the patch touches: a record
    per output with every input's checksum, as Snakemake's ``finished`` writes it."""
    hashed: list[str] = []

    class File(str):
        async def checksum(self, threshold=None, force=False, algorithm=None):
            hashed.append(str(self))
            return None if threshold == 0 else f"sha256:{self}-{threshold}"

    class Persistence:
        def __init__(self):
            self.records = {}

        async def finished(self, job):
            for output in job["output"]:
                self.records[output] = {str(f): await f.checksum(1000) for f in job["input"]}

    return File, Persistence, hashed


def _finish(persistence, File, outputs=3, inputs=4):
    job = {
        "output": [f"out{i}" for i in range(outputs)],
        "input": [File(f"in{i}") for i in range(inputs)],
    }
    asyncio.run(persistence.finished(job))
    return persistence.records


def test_unpatched_every_output_hashes_every_input_again():
    File, Persistence, hashed = _classes()
    _finish(Persistence(), File)
    assert len(hashed) == 3 * 4


def test_patched_each_input_is_hashed_once_and_the_records_are_the_same():
    File, Persistence, hashed = _classes()
    expected = _finish(Persistence(), File)
    hashed.clear()
    assert checksum_inputs_once(Persistence, File)
    assert _finish(Persistence(), File) == expected
    assert sorted(hashed) == [f"in{i}" for i in range(4)]
    hashed.clear()
    _finish(Persistence(), File)  # the next job hashes its inputs afresh
    assert len(hashed) == 4
    assert not checksum_inputs_once(Persistence, File)  # patched once only


def test_checksums_outside_a_record_and_forced_ones_are_untouched():
    File, Persistence, hashed = _classes()
    checksum_inputs_once(Persistence, File)
    for _ in range(2):
        asyncio.run(File("a").checksum(1000))
        asyncio.run(File("b").checksum(None, force=True))
    assert hashed == ["a", "b", "a", "b"]


def test_snakemakes_own_classes_have_what_the_patch_needs():
    from snakemake.io import _IOFile
    from snakemake.persistence import PersistenceBase

    assert asyncio.iscoroutinefunction(PersistenceBase.finished)
    assert asyncio.iscoroutinefunction(_IOFile.checksum)
