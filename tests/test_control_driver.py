"""The driver on a virtual bus: replies parsed into telemetry, a listener that survives any
frame, sends with a timeout, the clean stop retried through a refused send or a bus-off
and reported when it could not get out, telemetry as old as its frame, every frame in the
traffic log."""

from __future__ import annotations

import itertools
import os
import time

import can
import pytest
from can.interfaces.virtual import VirtualBus

from exoadapt.control.device import read_device
from exoadapt.control.driver import MotorDriver, reply_filter, to_message
from exoadapt.control.protocol import MITCommand, MotorReply, pack_command, reply_frame
from exoadapt.control.telemetry import CanTrafficLog, read_can_log

DEVICE = read_device(firmware="v2")
_channels = itertools.count()


@pytest.fixture
def buses():
    channel = f"driver-test-{os.getpid()}-{next(_channels)}"
    host = can.Bus(interface="virtual", channel=channel)
    motor = can.Bus(interface="virtual", channel=channel)
    yield host, motor
    host.shutdown()
    motor.shutdown()


def reply(position: float = 1.0, error: int = 0) -> can.Message:
    frame = reply_frame(MotorReply(1, position, 0.5, 1.0, 35.0, error), DEVICE)
    return to_message(frame)


def test_replies_become_telemetry_and_garbage_is_counted(buses):
    host, motor = buses
    driver = MotorDriver(host, DEVICE)
    try:
        assert driver.latest() is None
        motor.send(reply(1.0))
        first = driver.wait_for_reply(0, 2.0)
        assert first is not None and first.sequence == 1
        assert first.reply.position == pytest.approx(1.0, abs=1e-3)
        for data in (b"", b"\x01\x02", bytes(8)):  # too short, too short, motor 0
            motor.send(can.Message(arbitration_id=0, data=data, is_extended_id=False))
        # Another id: the bus's filter keeps it from the listener altogether.
        motor.send(can.Message(arbitration_id=0x2901, data=bytes(8), is_extended_id=True))
        motor.send(reply(1.2))
        second = driver.wait_for_reply(1, 2.0)
        assert second is not None and second.reply.position == pytest.approx(1.2, abs=1e-3)
        health = driver.health()
        assert health.replies == 2 and health.malformed == 3
        assert "malformed frame" in health.last_error
        assert driver.wait_for_reply(2, 0.05) is None  # nothing newer: a timeout, no error
    finally:
        driver.close()


@pytest.mark.parametrize("firmware", ["v2", "v3"])
def test_only_this_motors_reply_id_is_telemetry(firmware):
    """Frames that look like this motor's reply but are not: another node's frame whose byte
    0 is the motor id (what a 1.x/2.x reply is told by), an error frame and a remote frame
    with a reply's bytes on the reply id. None becomes telemetry, so the telemetry ages and
    the staleness stop, which reads its age, fires as if they were not there."""
    device = read_device(firmware=firmware)
    channel = f"driver-test-{os.getpid()}-{next(_channels)}"
    host = can.Bus(interface="virtual", channel=channel)
    motor = can.Bus(interface="virtual", channel=channel)
    driver = MotorDriver(host, device)
    genuine = reply_frame(MotorReply(device.motor_id, 0.3, 0.0, 0.5, 30.0, 0), device)
    lookalikes = [
        can.Message(arbitration_id=genuine.arbitration_id + 1, data=genuine.data,
                    is_extended_id=genuine.is_extended_id),
        can.Message(arbitration_id=genuine.arbitration_id, data=genuine.data,
                    is_extended_id=genuine.is_extended_id, is_error_frame=True),
        can.Message(arbitration_id=genuine.arbitration_id, is_remote_frame=True, dlc=8,
                    is_extended_id=genuine.is_extended_id),
    ]  # fmt: skip
    try:
        motor.send(to_message(genuine))
        first = driver.wait_for_reply(0, 2.0)
        assert first is not None and first.reply.position == pytest.approx(0.3, abs=1e-3)
        for message in lookalikes:
            motor.send(message)
        assert driver.wait_for_reply(first.sequence, 0.3) is None
        assert driver.latest() == first  # its age keeps growing
        health = driver.health()
        assert health.replies == 1
        assert health.malformed == 2  # the other node's frame never arrived: filtered
        assert "remote frame" in health.last_error
        motor.send(to_message(genuine))  # the motor itself is still heard
        assert driver.wait_for_reply(first.sequence, 2.0) is not None
    finally:
        driver.close()
        host.shutdown()
        motor.shutdown()


def test_the_bus_filter_passes_the_reply_id_alone():
    for firmware, (can_id, extended) in {"v2": (0x000, False), "v3": (0x2901, True)}.items():
        device = read_device(firmware=firmware)
        assert reply_filter(device) == {
            "can_id": can_id,
            "can_mask": 0x1FFFFFFF if extended else 0x7FF,
            "extended": extended,
        }


class RefusingBus(VirtualBus):
    """A virtual bus that refuses sends as a full transmit queue or a bus-off does: the
    first ``fail_first`` sends, then every send while ``refuse(message)`` says so."""

    def __init__(self, *args, fail_first: int = 0, refuse=None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.fail_first = fail_first
        self.refuse = refuse or (lambda message: False)
        self.timeouts: list[float | None] = []

    def send(self, msg, timeout=None):
        self.timeouts.append(timeout)
        if self.fail_first > 0 or self.refuse(msg):
            self.fail_first -= 1
            raise can.CanOperationError("Transmit buffer full [Error Code 105]")
        super().send(msg, timeout)


@pytest.fixture
def refusing(tmp_path):
    made = []

    def make(**kwargs):
        channel = f"driver-test-{os.getpid()}-{next(_channels)}"
        host = RefusingBus(channel=channel, **kwargs)
        motor = can.Bus(interface="virtual", channel=channel)
        log = CanTrafficLog(tmp_path / "can.log")
        driver = MotorDriver(host, DEVICE, traffic_log=log)
        made.append((driver, log, host, motor))
        return driver, host, motor, log

    yield make
    for driver, log, host, motor in made:
        driver.close()
        log.close()
        host.shutdown()
        motor.shutdown()


def sent_frames(log: CanTrafficLog, tmp_path) -> list[bytes]:
    log.close()  # published
    return [bytes(f.data) for f in read_can_log(tmp_path / "can.log").frames if not f.is_rx]


ZERO = pack_command(MITCommand.zero(), DEVICE.protocol)


def test_every_send_has_the_device_files_timeout(refusing):
    driver, host, _, _ = refusing()
    driver.enter()
    driver.command(MITCommand.zero())
    assert host.timeouts == [DEVICE.stop.send_timeout_s] * 2


def test_a_stop_frame_the_bus_refuses_is_retried(refusing, tmp_path):
    driver, _, motor, log = refusing(fail_first=3)  # a full queue for three tries
    outcome = driver.stop_motor()
    assert outcome.sent and outcome.failures == ()
    assert driver.stopped_at is not None
    assert bytes(motor.recv(1.0).data) == ZERO
    assert motor.recv(1.0).data == DEVICE.protocol.exit
    driver.stop_motor()  # again: both frames again
    assert sent_frames(log, tmp_path) == [ZERO, DEVICE.protocol.exit] * 2


def test_a_bus_off_that_recovers_within_the_retry_time_still_stops(refusing):
    """A bus-off recovered by the controller's restart-ms (100 ms in hardware/BRINGUP.md):
    the stop's retries outlast it."""
    off_until = time.monotonic() + 0.1
    driver, _, motor, _ = refusing(refuse=lambda message: time.monotonic() < off_until)
    outcome = driver.stop_motor()
    assert time.monotonic() >= off_until
    assert outcome.sent and driver.stopped_at is not None
    assert "the zero command not sent" not in " ".join(outcome.failures)
    assert bytes(motor.recv(1.0).data) == ZERO
    assert motor.recv(1.0).data == DEVICE.protocol.exit


def test_a_stop_that_cannot_send_its_exit_frame_says_so(refusing, tmp_path, caplog):
    driver, _, _, log = refusing(refuse=lambda message: True)  # bus-off, never recovered
    began = time.monotonic()
    outcome = driver.stop_motor()
    took = time.monotonic() - began
    assert not outcome.sent and driver.stopped_at is None
    assert [f.split(" not sent")[0] for f in outcome.failures] == [
        "the zero command",
        "the exit frame",
    ]
    assert driver.stop_failure.startswith("the exit frame not sent")
    assert "Transmit buffer full" in driver.stop_failure
    # Bounded: each frame is retried for retry_s, then given up.
    assert 2 * DEVICE.stop.retry_s <= took < 2 * DEVICE.stop.retry_s + 0.5
    assert "THE MOTOR MAY STILL BE IN MOTOR MODE" in caplog.text
    assert sent_frames(log, tmp_path) == []


def test_the_exit_frame_goes_out_when_only_the_zero_command_fails(refusing, tmp_path):
    driver, _, motor, log = refusing(refuse=lambda message: bytes(message.data) == ZERO)
    outcome = driver.stop_motor()
    assert outcome.sent and driver.stopped_at is not None
    assert len(outcome.failures) == 1 and outcome.failures[0].startswith("the zero command")
    assert motor.recv(1.0).data == DEVICE.protocol.exit
    assert sent_frames(log, tmp_path) == [DEVICE.protocol.exit]


def test_telemetry_age_counts_from_the_frames_receive_stamp():
    """On socketcan a frame's timestamp is the kernel's receive time: a reply that waited
    50 ms in a queue is 50 ms old when the loop reads it."""
    channel = f"driver-test-{os.getpid()}-{next(_channels)}"
    host = can.Bus(interface="virtual", channel=channel)
    motor = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    driver = MotorDriver(host, DEVICE, frame_timestamps=True)
    try:
        waited = reply(1.0)
        waited.timestamp = time.time() - 0.05
        motor.send(waited)
        telemetry = driver.wait_for_reply(0, 2.0)
        assert telemetry is not None
        assert driver.clock() - telemetry.received_at >= 0.05
        fresh = reply(1.1)
        fresh.timestamp = time.time()
        motor.send(fresh)
        telemetry = driver.wait_for_reply(1, 2.0)
        assert telemetry is not None and driver.clock() - telemetry.received_at < 0.04
    finally:
        driver.close()
        host.shutdown()
        motor.shutdown()


def test_received_frames_reach_the_traffic_log(buses, tmp_path):
    host, motor = buses
    log = CanTrafficLog(tmp_path / "can.log")
    driver = MotorDriver(host, DEVICE, traffic_log=log)
    try:
        driver.enter()
        motor.send(reply(0.7))
        assert driver.wait_for_reply(0, 2.0) is not None
    finally:
        driver.close()
        log.close()
    frames = read_can_log(tmp_path / "can.log").frames
    assert [f.is_rx for f in frames] == [False, True]
    assert bytes(frames[0].data) == DEVICE.protocol.enter
