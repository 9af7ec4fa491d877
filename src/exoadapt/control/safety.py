"""The exoskeleton's safety logic as explicit, separately testable pieces.

- ``limit_command``: a pure function that makes one MIT command safe to send: gains,
  targets and the torque it produces at the current state kept within the limits in force
  (``hardware/ak60_6.yaml``), saying what it changed and why.
- ``ThermalBudget``: the motor's continuous-torque budget, the exponentially weighted mean of
  torque^2, which lets the peak torque through while there is budget left.
- ``SafetyMonitor``: the stop conditions, checked every cycle on the newest telemetry, with
  time passed in; a stop is latched until ``reset``.
- ``Watchdog`` and ``EStop``: the two pieces with threads and signals, kept small, for the
  driver to send its stop sequence when the loop stalls or the operator stops it.

A stop is decided here and carried out by the loop and the driver (a damped stop, except
for the reasons in ``LIMP_AT_ONCE``; then the zero command and the exit frame); nothing
here does I/O on the bus.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields
from enum import StrEnum
from types import FrameType
from typing import Any, Protocol

from exoadapt.control.controller import commanded_torque
from exoadapt.control.device import Device, Limits
from exoadapt.control.protocol import MITCommand, MotorReply

logger = logging.getLogger(__name__)


# --- One command ---------------------------------------------------------------------------
class NonFiniteInput(ValueError):
    """A NaN or infinity reached the limiter: that is a stop, never something to clamp."""


# Machine-readable codes, each the start of a reason ``limit_command`` returns
# ("code: detail").
KP_CLAMPED = "kp_clamped"
KD_CLAMPED = "kd_clamped"
POSITION_CLAMPED = "position_clamped"
VELOCITY_CLAMPED = "velocity_clamped"
FEEDFORWARD_CLAMPED = "feedforward_clamped"
TORQUE_LIMITED = "torque_limited"
GAINS_DROPPED = "gains_dropped"


def limit_command(
    command: MITCommand, q: float, dq: float, limits: Limits, torque_allowed: float
) -> tuple[MITCommand, list[str]]:
    """``command`` made safe to send at the state (q rad, dq rad/s), and the reasons (each
    ``"code: detail"``, codes above) for everything changed; no reasons: sent as asked.

    In order: kp and kd into [0, kp_max] and [0, kd_max]; the position target into the soft
    span and the velocity target into +-speed_rad_s (only where their gain is non-zero, as
    otherwise they apply no torque); the feed-forward into +-A, with
    A = min(torque_allowed, peak_torque_nm). Then, if ``commanded_torque`` at this state
    still exceeds +-A, the command's constant part ``torque + kp position + kd velocity`` is
    moved just enough to bring it to +-A: the stiffness and damping stay as asked, only
    their equilibrium moves. The position target takes the change first (a saturated
    reference: it moves toward q, or past it, within the soft span), then the feed-forward (within
    +-A), then the velocity target; should that not suffice (possible only with q outside
    the soft span or |dq| beyond the speed limit, which ``SafetyMonitor`` stops for), the
    gains are dropped and the feed-forward alone gives +-A.

    The bound holds at this state to rounding; the drive applies the command at the states
    that follow until the next one, and the CAN encoding adds half a level of each field.
    """
    inputs = {**{f.name: getattr(command, f.name) for f in fields(command)}, "q": q, "dq": dq}
    inputs["torque_allowed"] = torque_allowed
    bad = {name: value for name, value in inputs.items() if not math.isfinite(value)}
    if bad:
        raise NonFiniteInput(f"not finite: {bad}")
    if torque_allowed < 0:
        raise ValueError(f"torque_allowed must be non-negative, got {torque_allowed}")
    allowed = min(torque_allowed, limits.peak_torque_nm)
    reasons: list[str] = []

    def clamp(code: str, value: float, low: float, high: float, unit: str) -> float:
        clamped = min(max(value, low), high)
        if clamped != value:
            reasons.append(f"{code}: {value:.4g} -> {clamped:.4g} {unit}")
        return clamped

    kp = clamp(KP_CLAMPED, command.kp, 0.0, limits.kp_max, "N m/rad")
    kd = clamp(KD_CLAMPED, command.kd, 0.0, limits.kd_max, "N m s/rad")
    position, velocity = command.position, command.velocity
    if kp > 0:
        position = clamp(
            POSITION_CLAMPED, position, limits.position.low, limits.position.high, "rad"
        )
    if kd > 0:
        velocity = clamp(
            VELOCITY_CLAMPED, velocity, -limits.speed_rad_s, limits.speed_rad_s, "rad/s"
        )
    torque = clamp(FEEDFORWARD_CLAMPED, command.torque, -allowed, allowed, "N m")
    limited = MITCommand(position, velocity, kp, kd, torque)

    asked = commanded_torque(limited, q, dq)
    if not math.isfinite(asked):  # finite but absurd inputs (|q| ~ 1e308) overflow
        raise NonFiniteInput(f"the torque at q={q}, dq={dq} overflows")
    target = min(max(asked, -allowed), allowed)
    if target == asked:
        return limited, reasons
    shortfall = target - asked  # the change of the constant part still to make, N m
    rounding = 1e-9 * max(1.0, allowed)  # what is left after a stage took its share
    if kp > 0:
        moved = limits.position.clamp(position + shortfall / kp)
        shortfall -= kp * (moved - position)
        position = moved
    if abs(shortfall) > rounding:
        moved = min(max(torque + shortfall, -allowed), allowed)
        shortfall -= moved - torque
        torque = moved
    if kd > 0 and abs(shortfall) > rounding:
        moved = min(max(velocity + shortfall / kd, -limits.speed_rad_s), limits.speed_rad_s)
        shortfall -= kd * (moved - velocity)
        velocity = moved
    reasons.append(f"{TORQUE_LIMITED}: {asked:.4g} -> {target:.4g} N m at q={q:.4g} rad")
    if abs(shortfall) > rounding:
        reasons.append(f"{GAINS_DROPPED}: the state is outside the limits; torque only")
        return MITCommand(position, velocity, 0.0, 0.0, target), reasons
    return MITCommand(position, velocity, kp, kd, torque), reasons


# --- Thermal budget ------------------------------------------------------------------------
def allowed_torque(mean_square_nm2: float, limits: Limits, knee: float = 0.5) -> float:
    """The torque magnitude (N m) the thermal budget allows, given the weighted mean of
    torque^2: the peak while the mean square is at most ``knee`` of the continuous torque's
    square, then falling linearly in the mean square to the continuous torque, which it
    reaches when the budget is spent (mean square = continuous^2) and keeps beyond.

    Torque applied at the allowed value settles at the continuous torque, from above."""
    budget = limits.continuous_torque_nm**2
    spent = mean_square_nm2 / budget
    if spent <= knee:
        return limits.peak_torque_nm
    if spent >= 1.0:
        return limits.continuous_torque_nm
    fraction = (spent - knee) / (1.0 - knee)
    return limits.peak_torque_nm - (limits.peak_torque_nm - limits.continuous_torque_nm) * fraction


class ThermalBudget:
    """The exponentially weighted mean of torque^2 over ``limits.thermal_time_constant_s``
    (a first-order model of the winding's heating, which goes with current^2, so with
    torque^2), and the torque it allows now (``allowed_torque``).

    Feed it the torque actually applied, the limited command's ``commanded_torque`` or the
    measured one, with the time it was held for."""

    def __init__(self, limits: Limits, knee: float = 0.5, mean_square_nm2: float = 0.0) -> None:
        if not 0.0 <= knee < 1.0:
            raise ValueError(f"knee must be in [0, 1), got {knee}")
        if not (math.isfinite(mean_square_nm2) and mean_square_nm2 >= 0):
            raise ValueError("mean_square_nm2 must be finite and non-negative")
        self.limits = limits
        self.knee = knee
        self._mean_square = mean_square_nm2

    @property
    def mean_square_nm2(self) -> float:
        return self._mean_square

    @property
    def rms_nm(self) -> float:
        return math.sqrt(self._mean_square)

    @property
    def spent(self) -> float:
        """The mean square as a fraction of the continuous torque's square (1: spent)."""
        return self._mean_square / self.limits.continuous_torque_nm**2

    def add(self, torque_nm: float, dt_s: float) -> None:
        """Account for ``torque_nm`` held for ``dt_s`` seconds (exact for a held torque)."""
        if not (math.isfinite(torque_nm) and math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"bad thermal sample: torque {torque_nm} N m for {dt_s} s")
        weight = -math.expm1(-dt_s / self.limits.thermal_time_constant_s)
        self._mean_square += weight * (torque_nm**2 - self._mean_square)

    def allowed(self) -> float:
        return allowed_torque(self._mean_square, self.limits, self.knee)

    def reset(self) -> None:
        self._mean_square = 0.0


# --- Stop conditions -----------------------------------------------------------------------
class StopReason(StrEnum):
    """Why the monitor stopped, machine-readable."""

    ESTOP = "estop"
    NO_TELEMETRY = "no_telemetry"
    STALE_TELEMETRY = "stale_telemetry"
    NON_FINITE_TELEMETRY = "non_finite_telemetry"
    MOTOR_ERROR = "motor_error"
    OVER_TEMPERATURE = "over_temperature"
    OVER_SPEED = "over_speed"
    POSITION_OUT_OF_RANGE = "position_out_of_range"
    NON_FINITE_COMMAND = "non_finite_command"
    PREDICTOR_FAILURE = "predictor_failure"
    WATCHDOG = "watchdog"
    LOOP_FAILURE = "loop_failure"  # the control loop raised
    SEND_FAILURE = "send_failure"  # a command could not be sent (a full queue, a bus-off)
    START_MISMATCH = "start_mismatch"  # the first reference too far from the arm: refused
    IMPLAUSIBLE_TEMPERATURE = "implausible_temperature"  # at start: refused


# Stops after which the motor goes limp at once, without the damped stop: the drive itself
# (its current, its encoder, its temperature) or the bus is suspect; the loop has stalled or
# failed; or a refused start, before which no torque was applied.
LIMP_AT_ONCE = frozenset(
    {
        StopReason.START_MISMATCH,
        StopReason.IMPLAUSIBLE_TEMPERATURE,
        StopReason.MOTOR_ERROR,
        StopReason.OVER_TEMPERATURE,
        StopReason.NON_FINITE_TELEMETRY,
        StopReason.WATCHDOG,
        StopReason.LOOP_FAILURE,
        StopReason.SEND_FAILURE,
    }
)


@dataclass(frozen=True)
class Verdict:
    """Go on (``reason`` None) or stop, with why: a code and a message for a person."""

    reason: StopReason | None = None
    message: str = "ok"
    time_s: float | None = None  # when the stop was decided

    @property
    def ok(self) -> bool:
        return self.reason is None

    @property
    def stop(self) -> bool:
        return self.reason is not None

    def __str__(self) -> str:
        return "ok" if self.ok else f"stop ({self.reason}): {self.message}"


OK = Verdict()


class _Flag(Protocol):
    """Anything with ``is_set()``: an ``EStop`` or a ``threading.Event``."""

    def is_set(self) -> bool: ...


class SafetyMonitor:
    """The stop conditions, checked on every cycle; no I/O, the caller passes the time.

    Stops: the e-stop is set; no reply within ``startup_grace_s`` of the start; the newest
    reply older than ``limits.reply_timeout_s``; telemetry not finite; a motor error code;
    the temperature above ``limits.temperature_c``; |dq| above ``limits.speed_rad_s``; q
    outside the soft span widened by ``position_tolerance_rad`` (the soft stops lie that
    far inside the mechanical stop); a non-finite command (a NaN reference, say); and what
    is reported: ``report_predictor_failure`` and ``trip`` (a watchdog, an operator).

    The first stop is latched: every later check returns it, unchanged, until ``reset``.
    Thread-safe, so a watchdog's thread may ``trip`` it while the loop checks.
    """

    def __init__(
        self,
        device: Device,
        estop: _Flag | None = None,
        startup_grace_s: float = 0.5,
        position_tolerance_rad: float = 0.05,
    ) -> None:
        if not (startup_grace_s >= 0 and position_tolerance_rad >= 0):
            raise ValueError("startup_grace_s and position_tolerance_rad must be non-negative")
        self.device = device
        self.limits = device.limits
        self.estop = estop
        self.startup_grace_s = startup_grace_s
        self.position_tolerance_rad = position_tolerance_rad
        self._started_at: float | None = None
        self._latched: Verdict | None = None
        self._lock = threading.Lock()

    @property
    def verdict(self) -> Verdict:
        """The latched stop, or ``OK``."""
        return self._latched or OK

    @property
    def stopped(self) -> bool:
        return self._latched is not None

    def start(self, now: float) -> None:
        """Begin the start-up grace at ``now`` (else the first check begins it)."""
        self._started_at = now

    def reset(self, now: float) -> None:
        """Clear a latched stop and begin a new start-up grace; refused while the e-stop is
        set (clear that first: it is the operator's decision)."""
        if self.estop is not None and self.estop.is_set():
            raise RuntimeError("the e-stop is still set: clear it before resetting the monitor")
        with self._lock:
            self._latched = None
            self._started_at = now

    def trip(self, now: float, reason: StopReason, message: str) -> Verdict:
        """Stop for ``reason`` (kept if an earlier stop is latched); returns the latched one."""
        with self._lock:
            if self._latched is None:
                self._latched = Verdict(StopReason(reason), message, now)
                logger.warning("safety stop at %.3f s: %s", now, self._latched)
            return self._latched

    def report_predictor_failure(self, now: float, message: str) -> Verdict:
        return self.trip(now, StopReason.PREDICTOR_FAILURE, f"predictor failed: {message}")

    def check(
        self,
        now: float,
        reply: MotorReply | None,
        reply_time: float | None,
        command: MITCommand | None = None,
    ) -> Verdict:
        """The verdict at ``now`` (s, the clock ``reply_time`` was taken on) given the newest
        reply (None: none yet) and the command about to be sent (None: none)."""
        if not math.isfinite(now):
            raise ValueError(f"now must be finite, got {now}")
        if self._latched is not None:
            return self._latched
        if self._started_at is None:
            self._started_at = now
        found = self._find_stop(now, reply, reply_time, command)
        return OK if found is None else self.trip(now, *found)

    def _find_stop(
        self,
        now: float,
        reply: MotorReply | None,
        reply_time: float | None,
        command: MITCommand | None,
    ) -> tuple[StopReason, str] | None:
        limits = self.limits
        if self.estop is not None and self.estop.is_set():
            why = getattr(self.estop, "reason", None)
            return StopReason.ESTOP, f"e-stop ({why})" if why else "e-stop"
        if reply is None:
            waited = now - (self._started_at if self._started_at is not None else now)
            if waited > self.startup_grace_s:
                return StopReason.NO_TELEMETRY, (
                    f"no reply from the motor {waited:.3f} s after the start "
                    f"(grace {self.startup_grace_s} s)"
                )
        else:
            if reply_time is None:
                raise ValueError("a reply needs the time it was received")
            age = now - reply_time
            if not age <= limits.reply_timeout_s:
                limit_ms = limits.reply_timeout_s * 1e3
                return StopReason.STALE_TELEMETRY, (
                    f"telemetry {age * 1e3:.1f} ms old (limit {limit_ms:.1f} ms)"
                )
            found = self._check_reply(reply)
            if found is not None:
                return found
        if command is not None:
            bad = {f.name: getattr(command, f.name) for f in fields(command)}
            bad = {name: value for name, value in bad.items() if not math.isfinite(value)}
            if bad:
                return StopReason.NON_FINITE_COMMAND, f"command not finite: {bad}"
        return None

    def _check_reply(self, reply: MotorReply) -> tuple[StopReason, str] | None:
        limits = self.limits
        measured = {
            "position": reply.position,
            "velocity": reply.velocity,
            "torque": reply.torque,
            "temperature_c": reply.temperature_c,
        }
        if reply.current_a is not None:
            measured["current_a"] = reply.current_a
        bad = {name: value for name, value in measured.items() if not math.isfinite(value)}
        if bad:
            return StopReason.NON_FINITE_TELEMETRY, f"telemetry not finite: {bad}"
        if reply.error_code != 0:
            name = self.device.error_name(reply.error_code)
            return StopReason.MOTOR_ERROR, f"motor error {reply.error_code} ({name})"
        if reply.temperature_c > limits.temperature_c:
            return StopReason.OVER_TEMPERATURE, (
                f"motor at {reply.temperature_c:.1f} degC (limit {limits.temperature_c:.1f})"
            )
        if abs(reply.velocity) > limits.speed_rad_s:
            return StopReason.OVER_SPEED, (
                f"elbow at {reply.velocity:.2f} rad/s (limit {limits.speed_rad_s:.2f})"
            )
        low = limits.position.low - self.position_tolerance_rad
        high = limits.position.high + self.position_tolerance_rad
        if not low <= reply.position <= high:
            return StopReason.POSITION_OUT_OF_RANGE, (
                f"elbow at {reply.position:.3f} rad, outside [{low:.3f}, {high:.3f}]"
            )
        return None


# --- Watchdog ------------------------------------------------------------------------------
class Watchdog:
    """Calls ``on_timeout`` once, from its own thread, when ``kick`` has not been called for
    ``timeout_s`` seconds after ``start`` (or the last kick). The control loop kicks it every
    completed cycle; the driver's callback sends the stop sequence. After firing it stays
    fired (``fired``) and its thread ends; ``stop`` ends it early and joins it, and a
    stopped watchdog may be started again. Exceptions from the callback are logged and kept
    in ``error``, never lost with the thread."""

    def __init__(
        self,
        timeout_s: float,
        on_timeout: Callable[[], Any],
        clock: Callable[[], float] = time.monotonic,
        name: str = "exoadapt-watchdog",
    ) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        self.timeout_s = timeout_s
        self.on_timeout = on_timeout
        self.clock = clock
        self.name = name
        self.error: BaseException | None = None
        self._last_kick = clock()
        self._fired = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def fired(self) -> bool:
        return self._fired.is_set()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def kick(self) -> None:
        self._last_kick = self.clock()  # one float store: no lock needed

    def start(self) -> None:
        if self.running:
            raise RuntimeError("the watchdog is already running")
        self._stopping.clear()
        self._fired.clear()
        self.error = None
        self.kick()
        self._thread = threading.Thread(target=self._watch, name=self.name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the watching thread and wait for it (a no-op when not running)."""
        self._stopping.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join()

    def wait_fired(self, timeout_s: float | None = None) -> bool:
        return self._fired.wait(timeout_s)

    def __enter__(self) -> Watchdog:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def _watch(self) -> None:
        while True:
            remaining = self._last_kick + self.timeout_s - self.clock()
            if remaining <= 0:
                break
            if self._stopping.wait(remaining):
                return
        if self._stopping.is_set():
            return
        self._fired.set()
        try:
            self.on_timeout()
        except BaseException as error:  # the thread would end silently otherwise
            self.error = error
            logger.exception("watchdog callback failed")


# --- E-stop --------------------------------------------------------------------------------
class EStop:
    """The operator's stop: a ``threading.Event`` that whoever stops sets (a button, a
    signal handler) and the monitor reads, with why (``reason``).

    ``install_signal_handlers`` makes SIGINT and SIGTERM set it instead of ending the
    program, so the loop can stop the motor cleanly; a second such signal while it is set
    goes on to the handlers that were there before (Ctrl-C twice still interrupts a program
    that hangs). Handlers can be installed only from the main thread."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason: str | None = None

    def trigger(self, reason: str = "operator") -> None:
        if not self.event.is_set():
            self.reason = reason
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()

    def wait(self, timeout_s: float | None = None) -> bool:
        return self.event.wait(timeout_s)

    def clear(self) -> None:
        self.reason = None
        self.event.clear()

    def install_signal_handlers(
        self,
        signals: Iterable[signal.Signals] = (signal.SIGINT, signal.SIGTERM),
        escalate: bool = True,
    ) -> Callable[[], None]:
        """Make ``signals`` trigger this e-stop; returns the function that puts the earlier
        handlers back (idempotent). With ``escalate``, a signal arriving while the e-stop is
        already set is passed on to the earlier handler."""
        previous: dict[signal.Signals, Any] = {}
        restored = False

        def restore() -> None:
            nonlocal restored
            if restored:
                return
            restored = True
            for number, handler in previous.items():
                signal.signal(number, signal.SIG_DFL if handler is None else handler)

        def handle(number: int, frame: FrameType | None) -> None:
            if not (escalate and self.is_set()):
                self.trigger(f"signal {signal.Signals(number).name}")
                return
            earlier = previous.get(signal.Signals(number))
            restore()
            if callable(earlier):
                earlier(number, frame)
            elif earlier in (signal.SIG_DFL, None):
                signal.raise_signal(number)  # the default action, now that it is back

        try:
            for number in signals:
                previous[signal.Signals(number)] = signal.signal(number, handle)
        except BaseException:  # e.g. not the main thread: leave nothing half installed
            restore()
            raise
        return restore

    @contextmanager
    def handling_signals(
        self,
        signals: Iterable[signal.Signals] = (signal.SIGINT, signal.SIGTERM),
        escalate: bool = True,
    ) -> Iterator[EStop]:
        """``install_signal_handlers`` for the duration of a ``with`` block."""
        restore = self.install_signal_handlers(signals, escalate)
        try:
            yield self
        finally:
            restore()
