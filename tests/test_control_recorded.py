"""Reading a session back from its CAN recording: a lockstep emulated session's own
``can.log`` (and the same frames as ``.blf`` and ``.asc``) against the session's telemetry,
for both firmware protocols; hand-made logs for the tracking error and every bad input."""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
from pathlib import Path

import can
import numpy as np
import pandas as pd
import pytest

from exoadapt.control.device import Device, read_device
from exoadapt.control.protocol import (
    Frame,
    MITCommand,
    MotorReply,
    command_frame,
    enter_frame,
    exit_frame,
    reply_frame,
    resolution,
    zero_frame,
)
from exoadapt.control.recorded import (
    COLUMNS,
    RecordedSession,
    read_recorded_session,
    time_order,
    tracking_error_rad,
)
from exoadapt.control.runner import SessionPaths, SessionRequest, run_session
from exoadapt.control.telemetry import read_can_log, read_telemetry
from exoadapt.errors import InputError
from exoadapt.retarget.contract import elbow_table_of

FIRMWARES = ("v2", "v3")
_channels = itertools.count()


# --- A lockstep emulated session -----------------------------------------------------------
@pytest.fixture(scope="module", params=FIRMWARES)
def emulated(request, tmp_path_factory) -> dict:
    firmware = request.param
    folder = tmp_path_factory.mktemp(f"emulated-{firmware}")
    t = np.arange(0, 5, 0.01)
    q = 1.0 + 0.3 * np.sin(2 * np.pi * 0.8 * t)
    replay = folder / "replay.parquet"
    elbow_table_of(t, q).to_parquet(replay)
    emulators: list = []
    summary = run_session(
        SessionRequest(
            subject="S01",
            task="recorded",
            out=folder / "session",
            replay=replay,
            channel=f"recorded-test-{os.getpid()}-{next(_channels)}",
            duration_s=0.8,  # past the start ramp
            rate_hz=500.0,
            firmware=firmware,
            timing="lockstep",
        ),
        emulator_setup=emulators.append,
    )
    assert summary["stop_reason"] == "end_of_session", summary["stop_message"]
    paths = SessionPaths(folder / "session")
    device = read_device(firmware=firmware)
    return {
        "device": device,
        "paths": paths,
        "emulator": emulators[0].state(),
        "session": read_recorded_session(paths.can_log, device),
        "telemetry": read_telemetry(paths.telemetry),
    }


def half_level(device: Device) -> float:
    """Half a reply position level, rad."""
    if device.protocol.firmware == "v2":
        return resolution(device.protocol.position, 16) / 2
    return math.radians(0.1) / 2


def test_every_reply_of_the_emulator_is_a_row(emulated):
    session: RecordedSession = emulated["session"]
    state = emulated["emulator"]
    counts = session.counts
    assert list(session.replies.columns) == list(COLUMNS)
    assert counts.replies == len(session.replies) == state.replies_sent > 200
    assert counts.commands == state.commands_received
    assert (counts.enter, counts.exit, counts.zero, counts.ignored) == (1, 1, 0, 0)
    assert counts.frames == len(read_can_log(emulated["paths"].can_log).frames)
    assert counts.frames == counts.replies + counts.commands + counts.enter + counts.exit
    replies = session.replies
    assert replies["t"].iloc[0] > 0 and replies["t"].is_monotonic_increasing
    assert replies["error_code"].eq(0).all()
    assert replies["temperature_c"].between(20, 30).all()


def test_q_and_commands_match_the_sessions_own_telemetry(emulated):
    device, replies = emulated["device"], emulated["session"].replies
    telemetry = emulated["telemetry"].sort_values("wall_time")
    # A cycle's row shows the newest reply received before it: the latest reply stamped
    # before the row's wall time.
    measured = pd.merge_asof(
        telemetry[telemetry["q"].notna()],
        replies[["timestamp", "q"]].rename(columns={"q": "q_recorded"}),
        left_on="wall_time",
        right_on="timestamp",
    )
    assert len(measured) > 190
    np.testing.assert_allclose(measured["q_recorded"], measured["q"], atol=half_level(device))
    # A reply comes after the command of the cycle whose row precedes it.
    sent = pd.merge_asof(
        replies,
        telemetry[["wall_time", "status", "command_position", "command_kp"]].rename(
            columns={"command_position": "telemetry_position", "command_kp": "telemetry_kp"}
        ),
        left_on="timestamp",
        right_on="wall_time",
        # In lockstep a reply stamped at a row's own instant was received before that
        # row's command went out: it answers the row before.
        allow_exact_matches=False,
    )
    sent = sent[sent["status"].isin(["ramp", "run"])]
    assert len(sent) > 190
    command_level = resolution(device.protocol.position, 16) / 2
    np.testing.assert_allclose(
        sent["command_position"], sent["telemetry_position"], atol=command_level
    )
    np.testing.assert_allclose(
        sent["command_kp"], sent["telemetry_kp"], atol=resolution(device.protocol.kp, 12) / 2
    )
    assert sent["command_kp"].iloc[1:].gt(0).all()  # the start ramp's first cycle: kp 0
    assert sent["command_kp"].is_monotonic_increasing


def test_enabled_is_between_the_enter_and_the_exit_frame(emulated):
    device, replies = emulated["device"], emulated["session"].replies
    frames = read_can_log(emulated["paths"].can_log).frames
    enter = [f.timestamp for f in frames if bytes(f.data) == device.protocol.enter]
    exit_ = [f.timestamp for f in frames if bytes(f.data) == device.protocol.exit]
    assert len(enter) == len(exit_) == 1
    expected = (replies["timestamp"] > enter[0]) & (replies["timestamp"] < exit_[0])
    assert (replies["enabled"] == expected).all()
    assert not replies["enabled"].iloc[-1]  # the reply to the stop's zero command
    assert replies["enabled"].sum() == len(replies) - 1


def test_the_tracking_error_of_the_emulated_session_is_small_and_finite(emulated):
    error = tracking_error_rad(emulated["session"])
    # Past the start ramp, a 0.3 rad 0.8 Hz sine tracked at kp 20 with no wearer.
    assert 0 < error < 0.25


@pytest.mark.parametrize("writer", [can.BLFWriter, can.ASCWriter], ids=["blf", "asc"])
def test_the_same_frames_as_blf_or_asc_give_the_same_table(emulated, tmp_path, writer):
    frames = read_can_log(emulated["paths"].can_log).frames
    suffix = ".blf" if writer is can.BLFWriter else ".asc"
    converted = tmp_path / f"session{suffix}"
    with writer(converted) as out:
        for frame in frames:
            out.on_message_received(frame)
    session = read_recorded_session(converted, emulated["device"])
    original = emulated["session"]
    assert session.counts == original.counts
    # An .asc file keeps only times relative to its start; its t still agrees.
    same = [c for c in COLUMNS if c != "timestamp" or writer is can.BLFWriter]
    pd.testing.assert_frame_equal(
        session.replies[same], original.replies[same], check_exact=False, rtol=0, atol=2e-6
    )


# --- Hand-made recordings ------------------------------------------------------------------
def write_log(path: Path, frames: list[tuple[float, Frame]], start: float = 1.7e9) -> Path:
    """A candump .log of ``frames`` at ``start`` + their times, written line by line
    (python-can's writer would raise a time before the first frame's to it)."""
    lines = []
    for t, frame in frames:
        can_id = (
            f"{frame.arbitration_id:08X}" if frame.is_extended_id else f"{frame.arbitration_id:03X}"
        )
        lines.append(f"({start + t:.6f}) can0 {can_id}#{frame.data.hex().upper()}\n")
    path.write_text("".join(lines))
    return path


def reply(device: Device, q: float) -> Frame:
    return reply_frame(MotorReply(device.motor_id, q, 0.0, 0.0, 30.0, 0), device)


def track(device: Device, position: float, kp: float = 20.0) -> Frame:
    return command_frame(MITCommand(position, 0.0, kp, 0.5, 0.0), device)


def hand_made(device: Device) -> list[tuple[float, Frame]]:
    """Replies and commands whose tracking error is known: only the two replies enabled
    and under kp > 0 count, errors 0.1 and 0.2 rad."""
    return [
        (0.000, reply(device, 0.5)),  # before any command and before enter
        (0.001, enter_frame(device)),
        (0.002, reply(device, 2.0)),  # enabled, but no command yet
        (0.003, track(device, 1.0)),
        (0.004, reply(device, 0.9)),  # error 0.1
        (0.005, track(device, 1.2)),
        (0.006, reply(device, 1.0)),  # error 0.2
        (0.007, track(device, 2.0, kp=0.0)),
        (0.008, reply(device, 0.0)),  # kp 0: not tracking
        (0.009, exit_frame(device)),
        (0.010, reply(device, 2.0)),  # disabled
        (0.011, zero_frame(device)),
    ]


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_the_tracking_error_is_the_rms_over_enabled_replies_with_stiffness(tmp_path, firmware):
    device = read_device(firmware=firmware)
    session = read_recorded_session(write_log(tmp_path / "hand.log", hand_made(device)), device)
    assert math.sqrt((0.1**2 + 0.2**2) / 2) == pytest.approx(0.158114, abs=1e-6)
    assert tracking_error_rad(session) == pytest.approx(0.158114, abs=2e-3)
    replies = session.replies
    assert session.counts.replies == 6 and session.counts.commands == 3
    assert (session.counts.enter, session.counts.exit, session.counts.zero) == (1, 1, 1)
    assert replies["enabled"].tolist() == [False, True, True, True, True, False]
    assert replies["command_position"].iloc[:2].isna().all()
    np.testing.assert_allclose(
        replies["command_position"].iloc[2:], [1.0, 1.2, 2.0, 2.0], atol=1e-3
    )
    np.testing.assert_allclose(replies["t"], [0.0, 0.002, 0.004, 0.006, 0.008, 0.010], atol=2e-6)
    assert replies["frame"].tolist() == [0, 2, 4, 6, 8, 10]


def test_the_tracking_error_is_nan_without_a_tracked_reply(tmp_path):
    device = read_device(firmware="v2")
    frames = [
        (0.0, enter_frame(device)),
        (0.001, track(device, 1.0, kp=0.0)),
        (0.002, reply(device, 0.5)),
    ]
    session = read_recorded_session(write_log(tmp_path / "limp.log", frames), device)
    assert math.isnan(tracking_error_rad(session))


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_other_nodes_and_other_motors_are_ignored(tmp_path, firmware):
    device = read_device(firmware=firmware)
    other = dataclasses.replace(device, motor_id=2)
    foreign = [
        (0.0005, reply(other, 1.5)),  # another motor's reply
        (0.0015, track(other, 1.5)),  # another motor's command
        (0.0025, Frame(0x123, bytes(8), not device.protocol.extended_id)),  # other id width
        (0.0035, Frame(0x7FF, b"\x00\x01", device.protocol.extended_id)),  # another node
    ]
    session = read_recorded_session(
        write_log(tmp_path / "busy.log", sorted(hand_made(device) + foreign, key=lambda f: f[0])),
        device,
    )
    assert session.counts.ignored == 4 and session.counts.replies == 6
    assert session.counts.frames == 16
    assert tracking_error_rad(session) == pytest.approx(0.158114, abs=2e-3)
    assert session.reply_ids == (reply(device, 0.0).arbitration_id,)


def test_a_small_reordering_is_put_back_in_time_order(tmp_path):
    device = read_device(firmware="v2")
    frames = hand_made(device)
    frames[3], frames[4] = frames[4], frames[3]  # a reply written before its command
    frames[3] = (0.0035, frames[3][1])
    session = read_recorded_session(write_log(tmp_path / "swapped.log", frames), device)
    assert session.replies["frame"].tolist() == [0, 2, 3, 6, 8, 10]
    assert session.replies["command_position"].iloc[2] == pytest.approx(1.0, abs=1e-3)


def test_a_cut_last_line_of_a_candump_log_is_dropped(tmp_path):
    device = read_device(firmware="v2")
    path = write_log(tmp_path / "cut.log", hand_made(device))
    text = path.read_text()
    path.write_text(text[: text.rstrip("\n").rfind("\n") + 20])
    session = read_recorded_session(path, device)
    assert session.cut_last_line is not None
    assert session.counts.frames == 11 and session.counts.zero == 0


# --- Bad input -----------------------------------------------------------------------------
def assert_names_the_file(path: Path, device: Device, *words: str) -> InputError:
    with pytest.raises(InputError) as caught:
        read_recorded_session(path, device)
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    said = message.removeprefix(f"{path}: ")  # the test's folder name says "truncated" too
    for word in words:
        assert word in said, message
    return caught.value


def test_missing_directory_unknown_format_and_garbage_files_are_refused(tmp_path):
    device = read_device(firmware="v2")
    assert_names_the_file(tmp_path / "missing.blf", device, "not found")
    assert_names_the_file(tmp_path, device, "directory")
    (tmp_path / "session.xyz").write_text("1 2 3\n")
    assert_names_the_file(tmp_path / "session.xyz", device, "unreadable", ".xyz")
    (tmp_path / "garbage.log").write_text("hello world\nnot a frame\n")
    assert_names_the_file(tmp_path / "garbage.log", device, "line 1")
    (tmp_path / "garbage.blf").write_bytes(np.random.default_rng(1).bytes(300))
    assert_names_the_file(tmp_path / "garbage.blf", device, "unreadable")
    (tmp_path / "empty.asc").write_text("not an asc file\n")
    assert_names_the_file(tmp_path / "empty.asc", device, "no CAN frames")


def test_a_truncated_blf_is_refused(tmp_path):
    device = read_device(firmware="v2")
    whole = tmp_path / "whole.blf"
    with can.BLFWriter(whole) as out:
        for t, frame in hand_made(device) * 20:
            out.on_message_received(
                can.Message(
                    timestamp=1.7e9 + t,
                    arbitration_id=frame.arbitration_id,
                    data=frame.data,
                    is_extended_id=frame.is_extended_id,
                )
            )
    data = whole.read_bytes()
    cut = tmp_path / "cut.blf"
    cut.write_bytes(data[: len(data) // 2])
    assert_names_the_file(cut, device, "truncated")
    cut.write_bytes(data[:10])
    assert_names_the_file(cut, device, "unreadable")


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_a_recording_without_a_reply_of_this_motor_is_refused(tmp_path, firmware):
    device = read_device(firmware=firmware)
    commands_only = [
        (0.001, enter_frame(device)),
        (0.003, track(device, 1.0)),
        (0.009, exit_frame(device)),
    ]
    path = write_log(tmp_path / "silent.log", commands_only)
    assert_names_the_file(path, device, "no reply of motor 1", firmware)
    other = read_device(firmware="v3" if firmware == "v2" else "v2")
    path = write_log(tmp_path / "other.log", hand_made(other))
    assert_names_the_file(path, device, "no reply of motor 1")


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_a_malformed_frame_on_the_motors_ids_is_refused_naming_it(tmp_path, firmware):
    device = read_device(firmware=firmware)
    good = reply(device, 1.0)
    short_reply = Frame(good.arbitration_id, good.data[:5], good.is_extended_id)
    command = track(device, 1.0)
    short_command = Frame(command.arbitration_id, command.data[:6], command.is_extended_id)
    for name, bad in (("reply", short_reply), ("command", short_command)):
        frames = hand_made(device)
        frames.insert(5, (0.0045, bad))
        path = write_log(tmp_path / f"bad-{name}.log", frames)
        error = assert_names_the_file(
            path, device, "frame 5", "malformed", f"0x{bad.arbitration_id:X}"
        )
        assert "bytes" in error.problem


def test_a_bad_zero_frame_is_refused(tmp_path):
    device = read_device(firmware="v3")
    frames = [*hand_made(device), (0.012, Frame(zero_frame(device).arbitration_id, b"\x07", True))]
    assert_names_the_file(write_log(tmp_path / "zero.log", frames), device, "frame 12", "zero")


def test_timestamps_going_backwards_are_refused(tmp_path):
    device = read_device(firmware="v2")
    frames = hand_made(device)
    frames[6] = (frames[6][0] - 1.0, frames[6][1])
    path = write_log(tmp_path / "backwards.log", frames)
    assert_names_the_file(path, device, "frame 6", "goes back")
    strict = write_log(tmp_path / "strict.log", [*hand_made(device), (0.0105, reply(device, 1.0))])
    with pytest.raises(InputError, match=r"strict\.log"):
        read_recorded_session(strict, device, reorder_tolerance_s=0.0)


def test_a_timestamp_that_is_not_a_number_is_refused():
    with pytest.raises(InputError, match=r"^x\.blf: frame 1: timestamp nan is not finite"):
        time_order(Path("x.blf"), [1.0, math.nan, 2.0], 0.01)
