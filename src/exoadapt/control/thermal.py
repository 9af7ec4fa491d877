"""The motor's thermal budget carried from one session to the next.

A winding heated by one trial is still warm at the next: six trials run back to back on
each arm. ``ThermalBudget`` (``exoadapt.control.safety``) models the heating as the
exponentially weighted mean of torque^2; this module keeps that mean per motor in a small
JSON state file (``state_path``: beside the rig's recordings) with the time it held.

- ``open_budget`` reads the state as it stands now: the stored mean square cooled over the
  time since (the weighted mean of a zero torque held for that long); no file: a cold
  motor. It then marks the state open, with the latest time the session may end.
- ``close_budget`` writes the budget as the session left it and marks the state closed.
- A state still open when the next session reads it was left by a session that never
  closed it (a crash, a SIGKILL): its budget is taken as spent at that session's latest
  end, the safe assumption, and cooled from there.

Times are epoch seconds (``time.time``): the state outlives the process.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from exoadapt.control.device import Limits
from exoadapt.control.safety import ThermalBudget
from exoadapt.errors import InputError
from exoadapt.io import atomic_write_json

log = logging.getLogger(__name__)

STATE_VERSION = 1


@dataclass(frozen=True)
class ThermalState:
    """One motor's budget at ``time`` (epoch s); ``open_until``: a session holding it may
    run until then (None: closed)."""

    motor: str
    mean_square_nm2: float
    time: float
    open_until: float | None = None
    version: int = STATE_VERSION


def state_path(folder: Path, channel: str, motor_id: int) -> Path:
    """The state file of motor ``motor_id`` on bus ``channel`` in ``folder``."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", channel)
    return Path(folder) / f"{safe}-motor{motor_id}.json"


def read_state(path: Path) -> ThermalState | None:
    """The state in ``path``; None when there is none. A file that is not a state is an
    InputError naming it (never silently a cold motor)."""
    if not path.exists():
        return None
    try:
        document = json.loads(path.read_text())
        state = ThermalState(
            motor=str(document["motor"]),
            mean_square_nm2=float(document["mean_square_nm2"]),
            time=float(document["time"]),
            open_until=None if document["open_until"] is None else float(document["open_until"]),
            version=int(document["version"]),
        )
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InputError(path, f"not a thermal state: {error!r}") from None
    if state.version != STATE_VERSION:
        raise InputError(path, f"thermal state version {state.version}, not {STATE_VERSION}")
    if not (math.isfinite(state.mean_square_nm2) and state.mean_square_nm2 >= 0):
        raise InputError(path, "the mean square torque must be finite and >= 0", "mean_square_nm2")
    if not math.isfinite(state.time):
        raise InputError(path, "the time is not finite", "time")
    return state


def budget_now(state: ThermalState | None, limits: Limits, now: float) -> ThermalBudget:
    """The budget ``state`` leaves at ``now``: cooled from its time (from a crashed
    session's latest end, spent)."""
    if state is None:
        return ThermalBudget(limits)
    held_at, mean_square = state.time, state.mean_square_nm2
    if state.open_until is not None:  # never closed: assume it ran hot to its end
        held_at = max(state.time, state.open_until)
        mean_square = max(mean_square, limits.continuous_torque_nm**2)
    budget = ThermalBudget(limits, mean_square_nm2=mean_square)
    budget.add(0.0, max(0.0, now - held_at))  # cooling: a zero torque held since
    return budget


def open_budget(
    path: Path, motor: str, limits: Limits, now: float, duration_s: float
) -> ThermalBudget:
    """The budget at ``now`` from ``path`` (see the module), with the state marked open
    until ``now + duration_s``."""
    state = read_state(path)
    if state is not None and state.open_until is not None:
        log.warning(
            "%s: the last session on %s never closed its thermal state; its budget is taken "
            "as spent",
            path,
            motor,
        )
    budget = budget_now(state, limits, now)
    _write(path, ThermalState(motor, budget.mean_square_nm2, now, now + duration_s))
    return budget


def close_budget(path: Path, motor: str, budget: ThermalBudget, now: float) -> None:
    _write(path, ThermalState(motor, budget.mean_square_nm2, now, None))


def _write(path: Path, state: ThermalState) -> None:
    atomic_write_json(path, asdict(state))
