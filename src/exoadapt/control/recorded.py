"""A recorded CAN session of the AK60-6, read back as a table of the motor's replies.

A session on the real motor leaves a recording of its CAN traffic: a candump ``.log`` (as
``CanTrafficLog`` writes, or ``candump -l``), a Vector ``.blf`` or an ``.asc``. The study's
analysis runs on such sessions as well as on emulated ones, so this module turns a
recording into one row per reply: the motor's telemetry, and the command in force when
the reply was sent.

Frames are told apart by their ids and their data, never by their direction: a recorder
may not mark it, and ``T``/``R`` say only which side of one program a frame was on. On the
motor's command id, the enter, exit and zero frames are counted and every other frame is
an MIT command. A reply is a frame that ``parse_reply`` accepts as this motor's. Firmware
1.x/2.x sends its replies to the master id with the motor id in byte 0; a frame on the
master id that names this motor (or is empty) and does not parse is an error, as is a
malformed frame on the command id. Everything else is another node's and is counted as
ignored.

Frames are taken in timestamp order. A live recorder stamps a sent frame before it writes
it, so a reply received meanwhile may come first in the file with a later stamp; frames
out of order by up to ``reorder_tolerance_s`` are put back in order, and a larger step
backwards (files joined together, a clock jump) is an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import pandas as pd

from exoadapt.control.device import Device
from exoadapt.control.driver import to_frame
from exoadapt.control.protocol import (
    Frame,
    MalformedFrame,
    MITCommand,
    command_id,
    parse_reply,
    unpack_command,
)
from exoadapt.control.telemetry import CAN_LOG_SUFFIX, read_can_log
from exoadapt.errors import InputError

REORDER_TOLERANCE_S = 0.01
TELEMETRY_COLUMNS = ("q", "dq", "torque_measured", "temperature_c")
COMMAND_COLUMNS = {
    "command_position": "position",
    "command_velocity": "velocity",
    "command_kp": "kp",
    "command_kd": "kd",
    "command_torque": "torque",
}
COLUMNS = (
    "t",
    "timestamp",
    *TELEMETRY_COLUMNS,
    "error_code",
    *COMMAND_COLUMNS,
    "enabled",
    "frame",
)
NO_COMMAND = MITCommand(math.nan, math.nan, math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class FrameCounts:
    """What the recording held; every frame is in exactly one of the last six counts."""

    frames: int  # read from the file
    replies: int
    commands: int  # MIT commands (the enter, exit and zero frames are not commands)
    ignored: int  # not this motor's: other ids, other motors' replies, error and remote frames
    enter: int
    exit: int
    zero: int


@dataclass(frozen=True, eq=False)
class RecordedSession:
    """One recording read back: ``replies`` has one row per reply, in time order.

    Columns: ``t`` (s since the first frame of the file), ``timestamp`` (the frame's own,
    s), ``q`` (rad), ``dq`` (rad/s), ``torque_measured`` (N m), ``temperature_c``,
    ``error_code``; the latest command sent before the reply, ``command_position`` (rad),
    ``command_velocity`` (rad/s), ``command_kp``, ``command_kd``, ``command_torque`` (N m,
    the feed-forward), all NaN before the first command; ``enabled`` (between an enter
    frame and an exit frame); ``frame`` (the reply's index in the file, from 0).
    """

    path: Path
    firmware: str
    replies: pd.DataFrame
    counts: FrameCounts
    reply_ids: tuple[int, ...]  # the arbitration ids the replies came on
    cut_last_line: str | None  # a candump .log's incomplete last line, dropped


def read_recorded_session(
    path: str | Path, device: Device, reorder_tolerance_s: float = REORDER_TOLERANCE_S
) -> RecordedSession:
    """The replies of ``device`` in the recording at ``path``, with the commands sent.

    An InputError naming the file for: a missing, unreadable, truncated or unknown-format
    file; no frames or no reply of this motor; a malformed frame on the motor's ids (which
    frame, and why); a timestamp more than ``reorder_tolerance_s`` before an earlier
    frame's."""
    path = Path(path)
    messages, cut_last_line = read_frames(path)
    if not messages:
        raise InputError(path, "no CAN frames in the recording")
    order = time_order(path, [message.timestamp for message in messages], reorder_tolerance_s)
    replies, counts, reply_ids = decode(path, messages, order, device)
    if counts.replies == 0:
        raise InputError(
            path,
            f"no reply of motor {device.motor_id} (firmware {device.protocol.firmware}) in "
            f"{counts.frames} frames ({counts.commands} commands, {counts.ignored} ignored): "
            "another motor id or firmware?",
        )
    return RecordedSession(
        path=path,
        firmware=device.protocol.firmware,
        replies=replies,
        counts=counts,
        reply_ids=reply_ids,
        cut_last_line=cut_last_line,
    )


def read_frames(path: Path) -> tuple[list[can.Message], str | None]:
    """Every frame in the file, in file order, and a candump log's cut last line."""
    if not path.exists():
        raise InputError(path, "CAN recording not found")
    if path.is_dir():
        raise InputError(path, "is a directory, not a CAN recording")
    if path.suffix == CAN_LOG_SUFFIX:
        # The project's reader drops the last line a kill cut short (telemetry.py).
        contents = read_can_log(path)
        return list(contents.frames), contents.cut_last_line
    try:
        with can.LogReader(path) as reader:
            messages = list(reader)
            declared_size = reader.file_size if isinstance(reader, can.BLFReader) else None
    except Exception as error:  # the readers raise anything from struct.error to zlib.error
        raise InputError(
            path, f"unreadable CAN recording ({type(error).__name__}: {error})"
        ) from None
    # A BLF reader stops quietly at a cut; a closed BLF's header says how long it was.
    size = path.stat().st_size
    if declared_size is not None and declared_size > size:
        raise InputError(
            path, f"truncated: the header says {declared_size} bytes, the file has {size}"
        )
    return messages, None


def time_order(path: Path, timestamps: list[float], tolerance_s: float) -> np.ndarray:
    """The frames' indices in time order (stable); an InputError for a non-finite
    timestamp or one more than ``tolerance_s`` before the latest so far."""
    stamps = np.asarray(timestamps, dtype=float)
    bad = np.flatnonzero(~np.isfinite(stamps))
    if bad.size:
        raise InputError(path, f"timestamp {stamps[bad[0]]} is not finite", f"frame {bad[0]}")
    latest = np.maximum.accumulate(stamps)
    back = np.flatnonzero(latest - stamps > tolerance_s)
    if back.size:
        index = int(back[0])
        raise InputError(
            path,
            f"timestamp {stamps[index]:.6f} goes back {latest[index] - stamps[index]:.6f} s "
            f"(more than {tolerance_s} s) before an earlier frame's",
            f"frame {index}",
        )
    return np.argsort(stamps, kind="stable")


def decode(
    path: Path, messages: list[can.Message], order: np.ndarray, device: Device
) -> tuple[pd.DataFrame, FrameCounts, tuple[int, ...]]:
    """The reply table, the counts and the reply ids of ``messages`` taken in ``order``."""
    protocol = device.protocol
    commands_on = command_id(device)
    zero_on = commands_on if protocol.zero_id is None else protocol.zero_id | device.motor_id
    first = messages[int(order[0])].timestamp
    rows: list[tuple] = []
    reply_ids: set[int] = set()
    counts = dict.fromkeys(("commands", "ignored", "enter", "exit", "zero"), 0)
    command, enabled = NO_COMMAND, False
    for index in order.tolist():
        message = messages[index]
        frame = to_frame(message)
        if (
            message.is_error_frame
            or message.is_remote_frame
            or frame.is_extended_id != protocol.extended_id
        ):
            counts["ignored"] += 1
            continue
        if frame.arbitration_id == zero_on and frame.data == protocol.zero:
            counts["zero"] += 1
            continue
        if frame.arbitration_id == commands_on:
            if frame.data == protocol.enter:
                counts["enter"] += 1
                enabled = True
            elif frame.data == protocol.exit:
                counts["exit"] += 1
                enabled = False
            else:
                try:
                    command = unpack_command(frame.data, protocol)
                except MalformedFrame as error:
                    raise _malformed(path, index, frame, str(error)) from None
                counts["commands"] += 1
            continue
        if frame.arbitration_id == zero_on:
            raise _malformed(path, index, frame, f"not the zero frame {protocol.zero.hex()}")
        try:
            reply = parse_reply(frame, device)
        except MalformedFrame as error:
            if _addressed_as_reply(frame, device):
                raise _malformed(path, index, frame, str(error)) from None
            counts["ignored"] += 1
            continue
        reply_ids.add(frame.arbitration_id)
        rows.append(
            (
                message.timestamp - first,
                message.timestamp,
                reply.position,
                reply.velocity,
                reply.torque,
                reply.temperature_c,
                reply.error_code,
                *(getattr(command, name) for name in COMMAND_COLUMNS.values()),
                enabled,
                index,
            )
        )
    table = pd.DataFrame.from_records(rows, columns=list(COLUMNS))
    table = table.astype({"error_code": "int64", "enabled": "bool", "frame": "int64"})
    return (
        table,
        FrameCounts(frames=len(messages), replies=len(rows), **counts),
        tuple(sorted(reply_ids)),
    )


def _addressed_as_reply(frame: Frame, device: Device) -> bool:
    """Whether ``frame`` is on this motor's reply id, so that it must parse. Firmware
    1.x/2.x replies share the master id among motors: there, byte 0 names the motor."""
    protocol = device.protocol
    if protocol.firmware == "v3":
        return frame.arbitration_id == protocol.reply_id | device.motor_id
    return frame.arbitration_id == protocol.reply_id and (
        not frame.data or frame.data[0] == device.motor_id
    )


def _malformed(path: Path, index: int, frame: Frame, why: str) -> InputError:
    return InputError(
        path,
        f"malformed frame on the motor's id 0x{frame.arbitration_id:X} [{frame.data.hex()}]: {why}",
        f"frame {index}",
    )


def tracking_error_rad(session: RecordedSession) -> float:
    """``replies_tracking_error_rad`` of the session's replies."""
    return replies_tracking_error_rad(session.replies)


def replies_tracking_error_rad(replies: pd.DataFrame) -> float:
    """The RMS of ``command_position - q`` over the replies while the motor was enabled
    and held to its command at the session's full stiffness (``command_kp`` at the largest
    kp commanded, within 0.1 %): how far the motor was from the reference it was asked to
    track, the start ramp's and the damped stop's cycles left out as the telemetry's
    ``run`` rows leave them. Each reply is set against the latest command before it, so the
    lag between a command and its reply is part of the error. Rows with a NaN are left
    out; NaN when no reply qualifies."""
    error = (replies["command_position"] - replies["q"]).to_numpy(float)
    kp = replies["command_kp"].to_numpy(float)
    enabled = replies["enabled"].to_numpy(bool)
    commanded = enabled & np.isfinite(kp)
    full_kp = float(kp[commanded].max()) if commanded.any() else 0.0
    kept = commanded & (kp > 0) & (kp >= 0.999 * full_kp) & np.isfinite(error)
    if not kept.any():
        return math.nan
    return float(np.sqrt(np.mean(error[kept] ** 2)))
