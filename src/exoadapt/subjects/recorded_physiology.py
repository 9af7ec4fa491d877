"""Real sEMG of a unit recorded on a rig, through the same pipeline as the twin's.

Beside a unit's CAN recordings (``exoadapt.subjects.recorded``), the brachioradialis sEMG
of each arm goes under ``emg/{arm}/`` in the unit's folder, one file per session (a Vicon
Nexus CSV export or a C3D file; the channel named by ``hardware.emg_channel``):

* ``mvc``: the maximal voluntary contraction the levels are normalised to;
* ``assisted_1`` .. ``assisted_N``: the scored trials with the exoskeleton;
* ``unassisted_1`` .. ``unassisted_N``: the same task without it, paired with them.

Each signal is processed as the twin's (``exoadapt.physiology.emg``: band-pass, full-wave
rectification, envelope, MVC normalisation); a trial's level is its mean normalised envelope
after the first ``SETTLE_S``. The unit's ``physiology.json`` has the twin's layout with only
the ``semg_BRD`` measure, and ``simulated: false``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from exoadapt.errors import InputError
from exoadapt.io import atomic_write_json
from exoadapt.physiology import emg
from exoadapt.subjects.physiology import SETTLE_S, SUMMARY_FILE, measure_means, reduction_pct
from exoadapt.subjects.recorded import one_file

EMG_FOLDER = "emg"
EMG_SUFFIXES = (".csv", ".c3d")
MVC_SESSION = "mvc"


def emg_file(folder: Path, arm: str, session: str) -> Path:
    """The one sEMG file of ``session`` of ``arm`` in a unit's recorded ``folder``."""
    return one_file(folder, f"{EMG_FOLDER}/{arm}/{session}", EMG_SUFFIXES, "sEMG recording")


def has_emg(folder: Path | None, arms: Sequence[str]) -> bool:
    return folder is not None and all((folder / EMG_FOLDER / arm).is_dir() for arm in arms)


def emg_sessions(labels: Sequence[str]) -> list[str]:
    """The sEMG sessions a unit needs: the MVC, each scored trial and its unassisted pair."""
    return [MVC_SESSION, *labels, *(unassisted_label(label) for label in labels)]


def unassisted_label(label: str) -> str:
    return label.replace("assisted", "unassisted", 1)


def emg_files(folder: Path, arms: Sequence[str], labels: Sequence[str]) -> list[str]:
    return [str(emg_file(folder, arm, s)) for arm in arms for s in emg_sessions(labels)]


def _read(path: Path, channel: str) -> emg.EmgRecording:
    reader = emg.read_emg_c3d if path.suffix.lower() == ".c3d" else emg.read_emg_csv
    return reader(path, channel)


def _envelope(path: Path, channel: str, settings: emg.EmgSettings) -> tuple[np.ndarray, float]:
    recording = _read(path, channel)
    try:
        return emg.process(recording.values, recording.rate_hz, settings), recording.rate_hz
    except ValueError as error:
        raise InputError(path, str(error), channel) from None


def recorded_semg(
    folder: Path,
    subject: str,
    task: str,
    task_index: int | None,
    arms: Sequence[str],
    labels: Sequence[str],
    channel: str,
    out: Path,
    settings: emg.EmgSettings = emg.DEFAULT_SETTINGS,
) -> dict:
    """A recorded unit's brachioradialis sEMG: each scored trial against its unassisted
    pair, MVC-normalised; ``physiology.json`` under ``out``."""
    per_arm = {}
    for arm in arms:
        mvc_path = emg_file(folder, arm, MVC_SESSION)
        envelope, rate = _envelope(mvc_path, channel, settings)
        try:
            mvc = emg.mvc_from(envelope, rate)
        except ValueError as error:
            raise InputError(mvc_path, f"as an MVC: {error}", channel) from None

        def level(session: str, arm: str = arm, mvc: float = mvc) -> float:
            envelope, rate = _envelope(emg_file(folder, arm, session), channel, settings)
            settled = envelope[round(SETTLE_S * rate) :]
            return emg.envelope_mean(emg.normalise_to_mvc(settled, mvc))

        pairs = []
        for label in labels:
            assisted, unassisted = level(label), level(unassisted_label(label))
            pairs.append(
                {
                    "trial": label,
                    "semg": {
                        "BRD": {
                            "assisted": assisted,
                            "unassisted": unassisted,
                            "reduction_pct": reduction_pct(assisted, unassisted),
                        }
                    },
                }
            )
        measures = measure_means(pairs, electrodes=("BRD",), metabolic=False)
        per_arm[arm] = {"mvc": mvc, "pairs": pairs, "measures": measures, "unpaired": []}
    summary = {
        "subject": subject,
        "task": task,
        "task_index": task_index,
        "simulated": False,
        "channel": channel,
        "settle_s": SETTLE_S,
        "per_arm": per_arm,
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / SUMMARY_FILE, summary)
    return summary
