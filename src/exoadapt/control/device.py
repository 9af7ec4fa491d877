"""The motor's description (``hardware/ak60_6.yaml``) as typed, checked objects: the two
MIT-mode protocols' encodings, the motor's constants and the limits in force.

The file is data, so a rig with other firmware or other limits edits it rather than the
code; everything that packs, parses, emulates or guards reads it from here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from exoadapt.errors import InputError
from exoadapt.paths import REPO_ROOT

DEVICE_FILE = REPO_ROOT / "hardware" / "ak60_6.yaml"
FIRMWARES = ("v2", "v3")  # 1.x/2.x and 3.x


@dataclass(frozen=True)
class Span:
    """A closed interval an encoded field covers (or a limit allows)."""

    low: float
    high: float

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"span low {self.low} must be below high {self.high}")

    @property
    def width(self) -> float:
        return self.high - self.low

    def clamp(self, value: float) -> float:
        return min(max(value, self.low), self.high)


@dataclass(frozen=True)
class Protocol:
    """One firmware generation's MIT-mode encoding."""

    firmware: str
    extended_id: bool
    command_id: int  # a command's arbitration id is command_id | motor_id
    # v3: a reply's id is reply_id | motor_id; v2: replies go to the master id reply_id and
    # name the motor in byte 0 (a parser accepts any id, the master id is configurable)
    reply_id: int
    position: Span  # rad
    velocity: Span  # rad/s
    torque: Span  # N m
    kp: Span  # N m / rad
    kd: Span  # N m s / rad
    enter: bytes
    exit: bytes
    zero: bytes
    zero_id: int | None  # None: the zero frame goes to command_id | motor_id


@dataclass(frozen=True)
class Limits:
    """What the controller may ask of the motor on the exoskeleton."""

    peak_torque_nm: float
    continuous_torque_nm: float
    thermal_time_constant_s: float
    speed_rad_s: float
    position: Span  # rad, soft stops inside the mechanical stop
    temperature_c: float
    kp_max: float
    kd_max: float
    reply_timeout_s: float  # at control_rate_hz
    watchdog_s: float  # at control_rate_hz
    control_rate_hz: float = 500.0  # the loop rate the two timeouts are set for

    def __post_init__(self) -> None:
        if not 0 < self.continuous_torque_nm <= self.peak_torque_nm:
            raise ValueError("limits: need 0 < continuous_torque_nm <= peak_torque_nm")
        for name in (
            "thermal_time_constant_s",
            "speed_rad_s",
            "reply_timeout_s",
            "watchdog_s",
            "control_rate_hz",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"limits.{name} must be positive")

    def at_rate(self, rate_hz: float) -> Limits:
        """These limits for a loop at ``rate_hz``: the timeouts keep their number of periods."""
        scale = self.control_rate_hz / rate_hz
        return replace(
            self,
            reply_timeout_s=self.reply_timeout_s * scale,
            watchdog_s=self.watchdog_s * scale,
            control_rate_hz=rate_hz,
        )


@dataclass(frozen=True)
class HardCaps:
    """What no option may loosen on a real bus (``check_hard_caps``): the two timeouts in
    seconds, whatever the loop's rate, and the slowest loop."""

    reply_timeout_s: float
    watchdog_s: float
    min_control_rate_hz: float

    def __post_init__(self) -> None:
        if not (self.reply_timeout_s > 0 and self.watchdog_s > 0 and self.min_control_rate_hz > 0):
            raise ValueError(f"hard_caps must be positive: {self}")


@dataclass(frozen=True)
class StartSettings:
    """How a session starts (``exoadapt.control.session``): refused when the first reference
    is farther than ``max_mismatch_rad`` from the measured angle, or when the motor's
    temperature at start lies outside ``idle_temperature_c`` (a wrong sensor offset, or a
    motor still hot); the torque limit and the gains ramp from zero over ``ramp_s``; the
    commanded reference moves no faster than ``reference_rate_rad_s``, then and after."""

    max_mismatch_rad: float
    ramp_s: float
    reference_rate_rad_s: float
    idle_temperature_c: Span

    def __post_init__(self) -> None:
        if not (self.max_mismatch_rad > 0 and self.ramp_s >= 0 and self.reference_rate_rad_s > 0):
            raise ValueError(f"start settings must be positive: {self}")


@dataclass(frozen=True)
class StopSettings:
    """How a session stops: a damped stop (kp 0, kd ``damping_kd``, no torque) for
    ``damped_s``, then the zero command and the exit frame; every stop frame is sent with a
    ``send_timeout_s`` timeout and retried for ``retry_s`` before the stop is given up as
    failed (and said so)."""

    damping_kd: float
    damped_s: float
    send_timeout_s: float
    retry_s: float

    def __post_init__(self) -> None:
        if not (self.damping_kd >= 0 and self.damped_s >= 0):
            raise ValueError(f"stop.damping_kd and stop.damped_s must be >= 0: {self}")
        if not (self.send_timeout_s > 0 and self.retry_s >= self.send_timeout_s):
            raise ValueError(f"stop: need 0 < send_timeout_s <= retry_s: {self}")


@dataclass(frozen=True)
class Device:
    model: str
    motor_id: int
    protocol: Protocol  # the firmware in force
    gear_ratio: float
    pole_pairs: int
    torque_constant_nm_per_a: float  # output side
    rotor_inertia_kg_m2: float
    rated_torque_nm: float
    peak_torque_nm: float
    temperature_offset_c: float
    error_codes: dict[int, str]
    limits: Limits
    hard_caps: HardCaps
    start: StartSettings
    stop: StopSettings

    def __post_init__(self) -> None:
        if not 0 < self.motor_id < 0x80:
            raise ValueError(f"motor_id {self.motor_id} must be 1..127")
        # The exoskeleton's limits within what the motor (its datasheet's figures above)
        # and its protocol's ranges allow.
        limits, protocol = self.limits, self.protocol
        position = protocol.position
        checks = (
            (limits.peak_torque_nm, self.peak_torque_nm, "limits.peak_torque_nm", "peak_torque_nm"),
            (limits.continuous_torque_nm, self.rated_torque_nm, "limits.continuous_torque_nm",
             "rated_torque_nm"),
            (limits.peak_torque_nm, protocol.torque.high, "limits.peak_torque_nm",
             "the protocol's torque range"),
            (limits.speed_rad_s, protocol.velocity.high, "limits.speed_rad_s",
             "the protocol's velocity range"),
            (limits.position.high, position.high, "limits.position_rad", "the protocol's range"),
            (-limits.position.low, -position.low, "limits.position_rad", "the protocol's range"),
            (limits.kp_max, protocol.kp.high, "limits.kp_max", "the protocol's kp range"),
            (limits.kd_max, protocol.kd.high, "limits.kd_max", "the protocol's kd range"),
            (self.stop.damping_kd, limits.kd_max, "stop.damping_kd", "limits.kd_max"),
            # The damped stop's torque at the speed limit stays within the peak.
            (self.stop.damping_kd * limits.speed_rad_s, limits.peak_torque_nm,
             "stop.damping_kd x limits.speed_rad_s", "limits.peak_torque_nm"),
            (self.start.reference_rate_rad_s, limits.speed_rad_s, "start.reference_rate_rad_s",
             "limits.speed_rad_s"),
        )  # fmt: skip
        for value, bound, name, source in checks:
            if value > bound:
                raise ValueError(f"{name} ({abs(value):g}) is past the motor's {source}")

    @property
    def reflected_inertia_kg_m2(self) -> float:
        """The rotor's inertia seen at the output shaft."""
        return self.rotor_inertia_kg_m2 * self.gear_ratio**2

    def at_rate(self, rate_hz: float) -> Device:
        """This device with its limits for a control loop at ``rate_hz``."""
        return replace(self, limits=self.limits.at_rate(rate_hz))

    def error_name(self, code: int) -> str:
        return self.error_codes.get(code, f"unknown_{code}")


def read_device(path: str | Path = DEVICE_FILE, firmware: str | None = None) -> Device:
    """The device described in ``path``, with its own firmware or ``firmware``."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise InputError(path, f"not a readable device description: {error}") from None
    try:
        return _device(document, firmware)
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"bad device description: {error!r}") from None


def _span(values: Any) -> Span:
    low, high = values
    return Span(float(low), float(high))


def _protocol(firmware: str, entry: dict[str, Any]) -> Protocol:
    frames = {name: bytes.fromhex(str(entry[name])) for name in ("enter", "exit", "zero")}
    for name in ("enter", "exit"):
        if len(frames[name]) != 8:
            raise ValueError(f"protocols.{firmware}.{name} must be 8 bytes")
    return Protocol(
        firmware=firmware,
        extended_id=bool(entry["extended_id"]),
        command_id=int(entry["command_id"]),
        reply_id=int(entry["reply_id"]),
        position=_span(entry["position_rad"]),
        velocity=_span(entry["velocity_rad_s"]),
        torque=_span(entry["torque_nm"]),
        kp=_span(entry["kp"]),
        kd=_span(entry["kd"]),
        enter=frames["enter"],
        exit=frames["exit"],
        zero=frames["zero"],
        zero_id=None if entry.get("zero_id") is None else int(entry["zero_id"]),
    )


def _device(document: dict[str, Any], firmware: str | None) -> Device:
    chosen = firmware or document["firmware"]
    if chosen not in FIRMWARES:
        raise ValueError(f"firmware {chosen!r} is not one of {FIRMWARES}")
    limits = document["limits"]
    return Device(
        model=str(document["model"]),
        motor_id=int(document["motor_id"]),
        protocol=_protocol(chosen, document["protocols"][chosen]),
        gear_ratio=float(document["gear_ratio"]),
        pole_pairs=int(document["pole_pairs"]),
        torque_constant_nm_per_a=float(document["torque_constant_nm_per_a"]),
        rotor_inertia_kg_m2=float(document["rotor_inertia_kg_m2"]),
        rated_torque_nm=float(document["rated_torque_nm"]),
        peak_torque_nm=float(document["peak_torque_nm"]),
        temperature_offset_c=float(document["temperature_offset_c"]),
        error_codes={int(k): str(v) for k, v in document["error_codes"][chosen].items()},
        limits=Limits(
            peak_torque_nm=float(limits["peak_torque_nm"]),
            continuous_torque_nm=float(limits["continuous_torque_nm"]),
            thermal_time_constant_s=float(limits["thermal_time_constant_s"]),
            speed_rad_s=float(limits["speed_rad_s"]),
            position=_span(limits["position_rad"]),
            temperature_c=float(limits["temperature_c"]),
            kp_max=float(limits["kp_max"]),
            kd_max=float(limits["kd_max"]),
            reply_timeout_s=float(limits["reply_timeout_s"]),
            watchdog_s=float(limits["watchdog_s"]),
            control_rate_hz=float(limits["control_rate_hz"]),
        ),
        hard_caps=HardCaps(
            reply_timeout_s=float(document["hard_caps"]["reply_timeout_s"]),
            watchdog_s=float(document["hard_caps"]["watchdog_s"]),
            min_control_rate_hz=float(document["hard_caps"]["min_control_rate_hz"]),
        ),
        start=StartSettings(
            max_mismatch_rad=float(document["start"]["max_mismatch_rad"]),
            ramp_s=float(document["start"]["ramp_s"]),
            reference_rate_rad_s=float(document["start"]["reference_rate_rad_s"]),
            idle_temperature_c=_span(document["start"]["idle_temperature_c"]),
        ),
        stop=StopSettings(
            damping_kd=float(document["stop"]["damping_kd"]),
            damped_s=float(document["stop"]["damped_s"]),
            send_timeout_s=float(document["stop"]["send_timeout_s"]),
            retry_s=float(document["stop"]["retry_s"]),
        ),
    )


def check_hard_caps(device: Device, kp: float, kd: float, real_bus: bool) -> None:
    """A ``ValueError`` naming the cap when a session's settings loosen what the device
    file allows: gains past ``limits.kp_max`` or ``kd_max`` (any bus), and on a real bus
    a loop slower than ``hard_caps.min_control_rate_hz`` or timeouts (at the loop's rate)
    longer than ``hard_caps``'s."""
    limits, caps = device.limits, device.hard_caps
    if not 0 <= kp <= limits.kp_max:
        raise ValueError(f"kp {kp:g} N m/rad is past the cap limits.kp_max {limits.kp_max:g}")
    if not 0 <= kd <= limits.kd_max:
        raise ValueError(f"kd {kd:g} N m s/rad is past the cap limits.kd_max {limits.kd_max:g}")
    if not real_bus:
        return
    if limits.control_rate_hz < caps.min_control_rate_hz:
        raise ValueError(
            f"a {limits.control_rate_hz:g} Hz loop is slower than the cap "
            f"hard_caps.min_control_rate_hz {caps.min_control_rate_hz:g} Hz"
        )
    for name in ("reply_timeout_s", "watchdog_s"):
        value, cap = getattr(limits, name), getattr(caps, name)
        if value > cap:
            raise ValueError(f"{name} {value:g} s is past the cap hard_caps.{name} {cap:g} s")
