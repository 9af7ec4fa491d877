"""The AK60-6's MIT-mode CAN frames, both firmware generations: pure packing and parsing.

A command is five fields packed most significant bit first into one 64-bit word, each a
fixed-point integer over its span (``Protocol``): firmware 1.x/2.x orders them
P16 V12 Kp12 Kd12 T12, firmware 3.x Kp12 Kd12 P16 V12 T12. A 1.x/2.x reply is
``id, P16 V12 T12, temperature, error``; a 3.x reply is big-endian
``int16 0.1 deg, int16 10 ERPM, int16 0.01 A, int8 degC, uint8 error`` (DESIGN section 5,
from CubeMars' AK series driver manual).

Quantisation. A value is clamped to its span, then rounded (exactly, halves up) to the
nearest of the ``2**bits`` levels, so a decoded value is within half a level,
``width / (2**bits - 1) / 2``, of the clamped one. Everything here is a pure function of
its arguments; a frame that is not a reply of this motor is a ``MalformedFrame`` naming
what is wrong.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from exoadapt.control.device import Device, Protocol, Span

COMMAND_BITS = {"position": 16, "velocity": 12, "kp": 12, "kd": 12, "torque": 12}
FIELD_ORDER = {
    "v2": ("position", "velocity", "kp", "kd", "torque"),
    "v3": ("kp", "kd", "position", "velocity", "torque"),
}
V2_REPLY_BITS = (("position", 16), ("velocity", 12), ("torque", 12))
V3_REPLY = struct.Struct(">hhhbB")  # 0.1 deg, 10 ERPM, 0.01 A, degC, error


class MalformedFrame(ValueError):
    """A frame that is not a well-formed reply of this motor; the message says why."""


@dataclass(frozen=True)
class MITCommand:
    """One MIT-mode command at the output shaft: the drive applies
    ``torque + kp (position - q) + kd (velocity - dq)``."""

    position: float  # rad
    velocity: float  # rad/s
    kp: float  # N m / rad
    kd: float  # N m s / rad
    torque: float  # N m, feed-forward

    @classmethod
    def zero(cls) -> MITCommand:
        """No torque and no stiffness: the command of a clean stop."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class MotorReply:
    """The drive's telemetry, in SI units at the output shaft."""

    motor_id: int
    position: float  # rad
    velocity: float  # rad/s
    torque: float  # N m (3.x: the phase current times the torque constant)
    temperature_c: float
    error_code: int
    current_a: float | None = None  # 3.x only


@dataclass(frozen=True)
class Frame:
    """What goes on the bus: an arbitration id and its data."""

    arbitration_id: int
    data: bytes
    is_extended_id: bool


# --- Fixed point ---------------------------------------------------------------------------
def to_fixed(value: float, span: Span, bits: int) -> int:
    """``value`` clamped to ``span`` as the nearest of ``2**bits`` levels (NaN and
    infinity refused: a non-finite command must never reach the bus)."""
    if not math.isfinite(value):
        raise ValueError(f"cannot encode {value}")
    levels = (1 << bits) - 1
    # Exact, halves rounded up: a frame is a plain function of the value, not of the float
    # rounding of (x - low) * levels / width (a span's centre is a half). Each float is an
    # integer over a power of two, so over the largest of the three denominators (their
    # least common multiple) the level is floor((x - low) levels / width + 1/2) in integers:
    # the same as rational arithmetic, ten times faster (a command is packed every cycle).
    x, x_scale = float(span.clamp(value)).as_integer_ratio()
    low, low_scale = float(span.low).as_integer_ratio()
    high, high_scale = float(span.high).as_integer_ratio()
    scale = max(x_scale, low_scale, high_scale)
    x *= scale // x_scale
    low *= scale // low_scale
    width = high * (scale // high_scale) - low
    return (2 * (x - low) * levels + width) // (2 * width)


def from_fixed(code: int, span: Span, bits: int) -> float:
    return span.low + code * span.width / ((1 << bits) - 1)


def resolution(span: Span, bits: int) -> float:
    """One level's width: the round trip errs by at most half of it."""
    return span.width / ((1 << bits) - 1)


# --- Commands ------------------------------------------------------------------------------
def command_id(device: Device) -> int:
    return device.protocol.command_id | device.motor_id


def pack_command(command: MITCommand, protocol: Protocol) -> bytes:
    """The 8 data bytes of ``command``."""
    word = 0
    for name in FIELD_ORDER[protocol.firmware]:
        bits = COMMAND_BITS[name]
        word = (word << bits) | to_fixed(getattr(command, name), getattr(protocol, name), bits)
    return word.to_bytes(8, "big")


def unpack_command(data: bytes, protocol: Protocol) -> MITCommand:
    """The command ``data`` encodes (what the drive, or the emulator, reads)."""
    if len(data) != 8:
        raise MalformedFrame(f"an MIT command has 8 bytes, got {len(data)}")
    word = int.from_bytes(data, "big")
    values: dict[str, float] = {}
    shift = 64
    for name in FIELD_ORDER[protocol.firmware]:
        bits = COMMAND_BITS[name]
        shift -= bits
        code = (word >> shift) & ((1 << bits) - 1)
        values[name] = from_fixed(code, getattr(protocol, name), bits)
    return MITCommand(**values)


def command_frame(command: MITCommand, device: Device) -> Frame:
    protocol = device.protocol
    return Frame(command_id(device), pack_command(command, protocol), protocol.extended_id)


def enter_frame(device: Device) -> Frame:
    return Frame(command_id(device), device.protocol.enter, device.protocol.extended_id)


def exit_frame(device: Device) -> Frame:
    return Frame(command_id(device), device.protocol.exit, device.protocol.extended_id)


def zero_frame(device: Device) -> Frame:
    protocol = device.protocol
    base = protocol.command_id if protocol.zero_id is None else protocol.zero_id
    return Frame(base | device.motor_id, protocol.zero, protocol.extended_id)


# --- Replies -------------------------------------------------------------------------------
def erpm_to_rad_s(erpm: float, device: Device) -> float:
    """Electrical rpm at the rotor to rad/s at the output."""
    return erpm / device.pole_pairs / device.gear_ratio * 2 * math.pi / 60


def rad_s_to_erpm(velocity: float, device: Device) -> float:
    return velocity * 60 / (2 * math.pi) * device.gear_ratio * device.pole_pairs


def reply_arbitration_id(device: Device) -> int:
    """The id this motor's replies come on: the master id for firmware 1.x/2.x (byte 0
    names the motor), ``reply_id | motor_id`` for 3.x."""
    protocol = device.protocol
    return protocol.reply_id if protocol.firmware == "v2" else protocol.reply_id | device.motor_id


def parse_reply(frame: Frame, device: Device) -> MotorReply:
    """The telemetry in ``frame``; ``MalformedFrame`` when it is not this motor's reply."""
    protocol = device.protocol
    if frame.is_extended_id != protocol.extended_id:
        kind = "extended" if protocol.extended_id else "standard"
        raise MalformedFrame(
            f"id 0x{frame.arbitration_id:X}: firmware {protocol.firmware} replies with {kind} ids"
        )
    if protocol.firmware == "v2":
        return _parse_v2(frame, device)
    return _parse_v3(frame, device)


def _parse_v2(frame: Frame, device: Device) -> MotorReply:
    expected = reply_arbitration_id(device)
    if frame.arbitration_id != expected:  # another node's frame, whatever its byte 0
        raise MalformedFrame(f"id 0x{frame.arbitration_id:X}, expected 0x{expected:X}")
    data = frame.data
    if len(data) != 8:
        raise MalformedFrame(f"a 1.x/2.x reply has 8 bytes, got {len(data)}")
    if data[0] != device.motor_id:
        raise MalformedFrame(f"reply of motor {data[0]}, expected {device.motor_id}")
    word = int.from_bytes(data[1:6], "big")
    values: dict[str, float] = {}
    shift = 40
    for name, bits in V2_REPLY_BITS:
        shift -= bits
        code = (word >> shift) & ((1 << bits) - 1)
        values[name] = from_fixed(code, getattr(device.protocol, name), bits)
    return MotorReply(
        motor_id=data[0],
        position=values["position"],
        velocity=values["velocity"],
        torque=values["torque"],
        temperature_c=data[6] + device.temperature_offset_c,
        error_code=data[7],
    )


def _parse_v3(frame: Frame, device: Device) -> MotorReply:
    expected = reply_arbitration_id(device)
    if frame.arbitration_id != expected:
        raise MalformedFrame(f"id 0x{frame.arbitration_id:X}, expected 0x{expected:X}")
    if len(frame.data) != V3_REPLY.size:
        raise MalformedFrame(f"a 3.x reply has {V3_REPLY.size} bytes, got {len(frame.data)}")
    position, speed, current, temperature, error = V3_REPLY.unpack(frame.data)
    current_a = current * 0.01
    return MotorReply(
        motor_id=device.motor_id,
        position=math.radians(position * 0.1),
        velocity=erpm_to_rad_s(speed * 10.0, device),
        torque=current_a * device.torque_constant_nm_per_a,
        temperature_c=float(temperature),
        error_code=error,
        current_a=current_a,
    )


def reply_frame(reply: MotorReply, device: Device) -> Frame:
    """The frame a drive sends for ``reply`` (the emulator's side of ``parse_reply``)."""
    protocol = device.protocol
    if protocol.firmware == "v2":
        word = 0
        for name, bits in V2_REPLY_BITS:
            word = (word << bits) | to_fixed(getattr(reply, name), getattr(protocol, name), bits)
        temperature = round(reply.temperature_c - device.temperature_offset_c)
        data = bytes(
            [
                device.motor_id,
                *word.to_bytes(5, "big"),
                min(max(temperature, 0), 255),
                reply.error_code & 0xFF,
            ]
        )
        return Frame(protocol.reply_id, data, False)

    def int16(value: float) -> int:
        return int(min(max(round(value), -32768), 32767))

    current = reply.torque / device.torque_constant_nm_per_a
    data = V3_REPLY.pack(
        int16(math.degrees(reply.position) / 0.1),
        int16(rad_s_to_erpm(reply.velocity, device) / 10.0),
        int16(current / 0.01),
        int(min(max(round(reply.temperature_c), -128), 127)),
        reply.error_code & 0xFF,
    )
    return Frame(protocol.reply_id | device.motor_id, data, True)
