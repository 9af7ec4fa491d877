"""The driver on a virtual bus: replies parsed into telemetry, a listener that survives any
frame, the clean stop's order even when a send fails, every frame in the traffic log."""

from __future__ import annotations

import itertools
import os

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


class FailingOnceBus(VirtualBus):
    """A virtual bus whose first send fails as a full transmit queue does."""

    failed = False

    def send(self, msg, timeout=None):
        if not self.failed:
            self.failed = True
            raise can.CanOperationError("transmit buffer full")
        super().send(msg, timeout)


def test_the_clean_stop_sends_the_exit_frame_even_when_the_zero_command_fails(tmp_path):
    channel = f"driver-test-{os.getpid()}-{next(_channels)}"
    host = FailingOnceBus(channel=channel)
    motor = can.Bus(interface="virtual", channel=channel)
    log = CanTrafficLog(tmp_path / "can.log")
    driver = MotorDriver(host, DEVICE, traffic_log=log)
    try:
        driver.stop_motor()  # the zero command fails, the exit frame goes out
        assert motor.recv(1.0).data == DEVICE.protocol.exit
        assert driver.stopped_at is not None
        driver.stop_motor()  # again: both frames this time
        assert bytes(motor.recv(1.0).data) == pack_command(MITCommand.zero(), DEVICE.protocol)
        assert motor.recv(1.0).data == DEVICE.protocol.exit
    finally:
        driver.close()
        log.close()
        host.shutdown()
        motor.shutdown()
    frames = read_can_log(tmp_path / "can.log").frames
    assert [bytes(f.data) for f in frames if not f.is_rx] == [
        DEVICE.protocol.exit,
        pack_command(MITCommand.zero(), DEVICE.protocol),
        DEVICE.protocol.exit,
    ]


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
