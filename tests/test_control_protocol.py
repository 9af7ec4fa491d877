"""The AK60-6 MIT-mode frames, both firmware generations: bit-exact packing against frames
computed by hand, parsing, quantisation bounds, and malformed frames refused."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from exoadapt.control.device import read_device
from exoadapt.control.protocol import (
    COMMAND_BITS,
    Frame,
    MalformedFrame,
    MITCommand,
    MotorReply,
    command_frame,
    enter_frame,
    exit_frame,
    from_fixed,
    pack_command,
    parse_reply,
    reply_frame,
    resolution,
    to_fixed,
    unpack_command,
    zero_frame,
)

V2 = read_device(firmware="v2")
V3 = read_device(firmware="v3")


# Worked by hand, field by field, code = floor((x - low) (2^bits - 1) / width + 1/2):
#   v2: p 1.0 in +-12.5, 16 bits: 13.5 * 65535 / 25 = 35389.44 -> 35389 = 0x8A3D
#       v -2.0 in +-45, 12 bits: 43 * 4095 / 90 = 1956.5 -> 1957 = 0x7A5 (a half: up)
#       kp 50 in 0..500: 409.5 -> 410 = 0x19A;  kd 1.0 in 0..5: 819 = 0x333
#       t 3.0 in +-15: 18 * 4095 / 30 = 2457 = 0x999
#   v3: p 1.0 in +-12.56: 13.56 * 65535 / 25.12 = 35376.4 -> 0x8A30
#       v -2.0 in +-60: 58 * 4095 / 120 = 1979.25 -> 0x7BB;  t 3.0 in +-12: 2559.4 -> 0x9FF
COMMAND = MITCommand(position=1.0, velocity=-2.0, kp=50.0, kd=1.0, torque=3.0)
HAND_PACKED = {
    "v2": "8A3D 7A5 19A 333 999",  # P16 V12 Kp12 Kd12 T12
    "v3": "19A 333 8A30 7BB 9FF",  # Kp12 Kd12 P16 V12 T12
}


@pytest.mark.parametrize("device", [V2, V3], ids=["v2", "v3"])
def test_a_command_packs_to_the_frame_computed_by_hand(device):
    expected = bytes.fromhex(HAND_PACKED[device.protocol.firmware].replace(" ", ""))
    assert pack_command(COMMAND, device.protocol) == expected
    frame = command_frame(COMMAND, device)
    assert frame.data == expected
    if device.protocol.firmware == "v2":
        assert (frame.arbitration_id, frame.is_extended_id) == (0x001, False)
    else:
        assert (frame.arbitration_id, frame.is_extended_id) == (0x801, True)


def test_the_zero_command_and_the_extremes_by_hand():
    # Every span centre is a half level up: p 0x8000, v 0x800, t 0x800; kp = kd = 0.
    assert pack_command(MITCommand.zero(), V2.protocol) == bytes.fromhex("8000800000000800")
    assert pack_command(MITCommand.zero(), V3.protocol) == bytes.fromhex("0000008000800800")
    top = MITCommand(position=99.0, velocity=99.0, kp=999.0, kd=99.0, torque=99.0)  # clamped
    assert pack_command(top, V2.protocol) == bytes.fromhex("FF" * 8)
    bottom = MITCommand(position=-99.0, velocity=-99.0, kp=-1.0, kd=-1.0, torque=-99.0)
    assert pack_command(bottom, V3.protocol) == bytes(8)


def test_special_frames():
    assert enter_frame(V2) == Frame(0x001, bytes.fromhex("FFFFFFFFFFFFFFFC"), False)
    assert exit_frame(V2) == Frame(0x001, bytes.fromhex("FFFFFFFFFFFFFFFD"), False)
    assert zero_frame(V2) == Frame(0x001, bytes.fromhex("FFFFFFFFFFFFFFFE"), False)
    assert enter_frame(V3) == Frame(0x801, bytes.fromhex("FFFFFFFFFFFFFFFC"), True)
    assert zero_frame(V3) == Frame(0x501, bytes.fromhex("00"), True)  # servo "set origin"


@pytest.mark.parametrize("device", [V2, V3], ids=["v2", "v3"])
def test_no_command_within_the_limits_looks_like_a_special_frame(device):
    # A special frame needs kp's 12 bits (almost) all set: kp near 500, beyond kp_max.
    assert device.limits.kp_max < device.protocol.kp.high * 0.99
    rng = np.random.default_rng(0)
    limits = device.limits
    for _ in range(2000):
        command = MITCommand(
            position=rng.uniform(limits.position.low, limits.position.high),
            velocity=rng.uniform(-limits.speed_rad_s, limits.speed_rad_s),
            kp=rng.uniform(0, limits.kp_max),
            kd=rng.uniform(0, limits.kd_max),
            torque=rng.uniform(-limits.peak_torque_nm, limits.peak_torque_nm),
        )
        data = pack_command(command, device.protocol)
        assert data not in (device.protocol.enter, device.protocol.exit, device.protocol.zero)


@pytest.mark.parametrize("device", [V2, V3], ids=["v2", "v3"])
def test_quantisation_round_trip_is_within_half_a_level(device):
    rng = np.random.default_rng(1)
    protocol = device.protocol
    for name, bits in COMMAND_BITS.items():
        span = getattr(protocol, name)
        half = resolution(span, bits) / 2
        values = rng.uniform(span.low - 1, span.high + 1, 5000)
        for value in values:
            decoded = from_fixed(to_fixed(value, span, bits), span, bits)
            assert abs(decoded - span.clamp(value)) <= half * (1 + 1e-9), (name, value)
    decoded = unpack_command(pack_command(COMMAND, protocol), protocol)
    for name, bits in COMMAND_BITS.items():
        step = resolution(getattr(protocol, name), bits)
        assert abs(getattr(decoded, name) - getattr(COMMAND, name)) <= step / 2 * (1 + 1e-9)


def _level_by_fractions(value: float, span, bits: int) -> int:
    """The definition, in rational arithmetic: floor((x - low) levels / width + 1/2)."""
    share = (Fraction(span.clamp(value)) - Fraction(span.low)) / (
        Fraction(span.high) - Fraction(span.low)
    )
    return math.floor(share * ((1 << bits) - 1) + Fraction(1, 2))


@pytest.mark.parametrize("device", [V2, V3], ids=["v2", "v3"])
def test_fixed_point_equals_rational_arithmetic_on_halves_ends_and_random_values(device):
    rng = np.random.default_rng(2)
    for name, bits in COMMAND_BITS.items():
        span = getattr(device.protocol, name)
        levels = (1 << bits) - 1
        codes = np.arange(0, levels + 1, max(1, levels // 500))
        # Exact level values and the halves between them (as near as floats get), the
        # ends, beyond the ends, tiny values, and random ones.
        exact = [from_fixed(int(c), span, bits) for c in codes]
        halves = [span.low + (c + 0.5) * span.width / levels for c in codes]
        nudged = [math.nextafter(h, side) for h in halves for side in (-math.inf, math.inf)]
        special = [span.low, span.high, span.low - 1, span.high + 1, 0.0, -0.0, 5e-324, 1e-300]
        values = [*exact, *halves, *nudged, *special, *rng.uniform(span.low, span.high, 2000)]
        for value in values:
            assert to_fixed(value, span, bits) == _level_by_fractions(value, span, bits), (
                name,
                value,
            )


def test_a_non_finite_value_is_never_encoded():
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="cannot encode"):
            pack_command(MITCommand(bad, 0.0, 0.0, 0.0, 0.0), V2.protocol)


def test_a_v2_reply_parses_to_the_values_computed_by_hand():
    # p 0x8000: -12.5 + 32768 * 25 / 65535; v 0x800, t 0x800 likewise; byte 6: 80 - 40 degC;
    # byte 7: error 3 (over-voltage).
    frame = Frame(0x000, bytes.fromhex("0180008008005003"), False)
    reply = parse_reply(frame, V2)
    assert reply.motor_id == 1
    assert reply.position == pytest.approx(-12.5 + 32768 * 25 / 65535, abs=1e-12)
    assert reply.velocity == pytest.approx(-45 + 2048 * 90 / 4095, abs=1e-12)
    assert reply.torque == pytest.approx(-15 + 2048 * 30 / 4095, abs=1e-12)
    assert reply.temperature_c == 40.0
    assert V2.error_name(reply.error_code) == "over_voltage"


def test_a_v3_reply_parses_to_the_values_computed_by_hand():
    # 900 x 0.1 deg = 90 deg; -100 x 10 ERPM over 14 pole pairs and 6:1; 150 x 0.01 A; 35 degC;
    # error 7 (stall).
    frame = Frame(0x2901, bytes.fromhex("0384FF9C00962307"), True)
    reply = parse_reply(frame, V3)
    assert reply.position == pytest.approx(math.pi / 2)
    assert reply.velocity == pytest.approx(-1000 / 14 / 6 * 2 * math.pi / 60)
    assert reply.current_a == pytest.approx(1.5)
    assert reply.torque == pytest.approx(1.5 * V3.torque_constant_nm_per_a)
    assert reply.temperature_c == 35.0
    assert V3.error_name(reply.error_code) == "stall"


def test_the_drive_side_reply_by_hand_and_round_trip():
    reply = MotorReply(1, position=0.5, velocity=1.0, torque=2.0, temperature_c=40.0, error_code=0)
    # p 13 * 65535 / 25 = 34078.2 -> 0x851E; v 46 * 4095 / 90 = 2093 = 0x82D;
    # t 17 * 4095 / 30 = 2320.5 -> 0x911; temperature 40 + 40 = 0x50.
    assert reply_frame(reply, V2) == Frame(0x000, bytes.fromhex("01851E82D9115000"), False)
    for device in (V2, V3):
        parsed = parse_reply(reply_frame(reply, device), device)
        assert parsed.position == pytest.approx(0.5, abs=2e-3)  # 0.1 deg on 3.x
        assert parsed.velocity == pytest.approx(1.0, abs=2e-2)  # 10 ERPM on 3.x
        assert parsed.torque == pytest.approx(2.0, abs=1e-2)
        assert parsed.temperature_c == 40.0


@pytest.mark.parametrize(
    ("device", "frame", "message"),
    [
        (V2, Frame(0x000, bytes(6), False), "8 bytes, got 6"),
        (V2, Frame(0x000, bytes.fromhex("0280008008005000"), False), "motor 2, expected 1"),
        (V2, Frame(0x001, bytes(8), True), "standard ids"),
        # Another node's frame whose byte 0 happens to be the motor id.
        (V2, Frame(0x123, bytes.fromhex("0180008008005000"), False), "expected 0x0"),
        (V3, Frame(0x2902, bytes(8), True), "expected 0x2901"),
        (V3, Frame(0x2901, bytes(7), True), "8 bytes, got 7"),
        (V3, Frame(0x001, bytes(8), False), "extended ids"),
    ],
)
def test_a_malformed_reply_is_refused_with_the_reason(device, frame, message):
    with pytest.raises(MalformedFrame, match=message):
        parse_reply(frame, device)


def test_a_command_frame_is_refused_when_it_is_not_eight_bytes():
    with pytest.raises(MalformedFrame, match="8 bytes"):
        unpack_command(bytes(7), V2.protocol)
