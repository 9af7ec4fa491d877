"""One assisted session: the control loop that tracks a predictor's reference with the
gravity-compensated PD law (paper eq. 16) on the AK60-6, under the safety monitor, writing
its telemetry and the CAN traffic as it goes.

Every cycle (``rate_hz``, default 500): read the newest telemetry; run the predictor when
its period is due (100 Hz) and push its output into the reference, stamped by the
settings' ``reference_timing`` (``lead``: in force at once, so the command runs the
forecast's horizon ahead of the arm; ``aligned``: in force at the time it is meant for);
sample the reference now (interpolated); build the command (``control_command``), bound it
(``limit_command``, with the thermal budget's allowed torque); check every stop condition
(``SafetyMonitor``); send it or stop; append the cycle's row; kick the watchdog; wait for
the next deadline. The waiting is a ``Pacer``'s: ``RealTime`` sleeps on the monotonic
clock, ``Lockstep`` advances the emulator's simulated time instead (the twin: the same
loop, deterministic and faster than real time).

The start is guarded (the device file's ``start``): no torque before the first reply; a
motor whose temperature then lies outside the plausible idle range, or a first reference
farther than ``max_mismatch_rad`` from the measured angle, is refused; the torque limit and
both gains ramp from zero over ``ramp_s`` (rows ``ramp``); the commanded reference never
moves faster than ``reference_rate_rad_s``. Entering motor mode and the first reply's wait
are inside the loop's ``try``/``finally``, so a failure there stops the motor too.

A stop (a fault, the e-stop, the end of the session, an exception) begins in the cycle it
is decided: a damped stop (kp 0, kd ``stop.damping_kd``) held for ``stop.damped_s``, its
cycles recorded as ``damping`` rows, then the clean stop (a zero command and the exit
frame, each retried); limp at once for the reasons in ``safety.LIMP_AT_ONCE`` and when a
damped command cannot be sent. The watchdog (real time only) sends the clean stop from its
own thread when the loop itself stalls. A stop whose exit frame never went out is in the
result (``stopped_cleanly`` False, ``stop_failure``), never silent.
The telemetry writer and the traffic log publish at least every quarter second, so a crash
or SIGKILL keeps what was recorded up to then.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import can
import numpy as np

from exoadapt.control.controller import (
    Forecast,
    LoadModel,
    NoReference,
    PDGains,
    Predictor,
    PredictorFailure,
    Reference,
    ReferenceTiming,
    check_timing,
    command_time,
    commanded_torque,
    control_command,
    step_predictor,
)
from exoadapt.control.device import Device
from exoadapt.control.driver import MotorDriver, Telemetry
from exoadapt.control.emulator import SIMULATED_EPOCH_S, MotorEmulator
from exoadapt.control.protocol import MITCommand, MotorReply
from exoadapt.control.safety import (
    LIMP_AT_ONCE,
    NonFiniteInput,
    SafetyMonitor,
    StopReason,
    ThermalBudget,
    Verdict,
    Watchdog,
    limit_command,
)

log = logging.getLogger(__name__)

END_OF_SESSION = "end_of_session"
RAMP = "ramp"  # a row of the start ramp (torque limit and gains below their full values)
DAMPING = "damping"  # a row of the damped stop
REFERENCE_RATE_LIMITED = "reference_rate_limited"  # a code in a row's ``limited``
SEND_ERRORS = (can.CanError, OSError)  # what a bus raises for a frame it cannot send


class Pacer(Protocol):
    """The loop's clock and how it waits: real time, or the emulator's simulated time."""

    real_time: bool

    def now(self) -> float: ...

    def stamp(self) -> float:
        """The time frames and telemetry rows are stamped with, to line up with each other:
        the epoch time in real time, the simulated time (from ``SIMULATED_EPOCH_S``) in
        lockstep."""
        ...

    def wait_until(self, deadline: float) -> None: ...

    def await_reply(self, driver: MotorDriver, timeout_s: float) -> None: ...

    def settle(self) -> None:
        """After the last frame: let the motor act on what was sent."""


class RealTime:
    """The monotonic clock; sleeps; the driver's receive thread delivers replies."""

    real_time = True

    def now(self) -> float:
        return time.monotonic()

    def stamp(self) -> float:
        return time.time()

    def wait_until(self, deadline: float) -> None:
        left = deadline - time.monotonic()
        if left > 0:
            time.sleep(left)

    def await_reply(self, driver: MotorDriver, timeout_s: float) -> None:
        driver.wait_for_reply(0, timeout_s)

    def settle(self) -> None:  # a real motor acts on frames as they arrive
        pass


class Lockstep:
    """Simulated time, for the twin: waiting to a deadline advances the emulator (manual
    mode: no threads) to it and then receives its replies in this thread
    (``MotorDriver(threaded=False).poll``). Deterministic, and as fast as the computer
    allows. A reply is stamped with the deadline it was received at, the loop's next
    cycle. ``on_time`` (tests: fault injection) sees the time after every wait."""

    real_time = False

    def __init__(
        self, emulator: MotorEmulator, on_time: Callable[[float], None] | None = None
    ) -> None:
        self.emulator = emulator
        self.on_time = on_time
        self._poll: Callable[[], int] | None = None

    def attach(self, driver: MotorDriver) -> None:
        self._poll = driver.poll

    def now(self) -> float:
        return self.emulator.time_s

    def stamp(self) -> float:
        return SIMULATED_EPOCH_S + self.emulator.time_s

    def wait_until(self, deadline: float) -> None:
        step = deadline - self.now()
        if step > 0:
            self.emulator.advance(step)
        if self._poll is not None:
            self._poll()
        if self.on_time is not None:
            self.on_time(self.now())

    def await_reply(self, driver: MotorDriver, timeout_s: float) -> None:
        timestep = self.emulator.plant.timestep_s
        end = self.now() + timeout_s
        while driver.latest() is None and self.now() < end:
            self.wait_until(self.now() + timestep)

    def settle(self) -> None:
        """One timestep, so the emulated drive handles the stop frames still on the bus."""
        self.wait_until(self.now() + self.emulator.plant.timestep_s)


class _Unpowered:
    """Stands in for the predictor of an unpowered session (never called)."""

    rate_hz = 100.0
    history_s = 0.0

    def predict(self, times: np.ndarray, q: np.ndarray, dq: np.ndarray) -> float:
        raise AssertionError("an unpowered session predicts nothing")


class MeasuredHistory:
    """The newest ``size`` measured samples (t, q, dq) as one contiguous (n, 3) array, with
    no copy per prediction: each sample is written twice, ``size`` rows apart, so the
    newest ``size`` rows are always one slice."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"a history holds at least one sample, not {size}")
        self._size = size
        self._rows = np.zeros((2 * size, 3))
        self._count = 0
        self.newest_time: float | None = None

    def __len__(self) -> int:
        return min(self._count, self._size)

    def append(self, t: float, q: float, dq: float) -> None:
        slot = self._count % self._size
        self._rows[slot] = self._rows[slot + self._size] = (t, q, dq)
        self._count += 1
        self.newest_time = t

    def samples(self) -> np.ndarray:
        """(n, 3), oldest first; a view, valid until the next ``append``."""
        if self._count <= self._size:
            return self._rows[: self._count]
        start = self._count % self._size
        return self._rows[start : start + self._size]


@dataclass(frozen=True)
class LoopSettings:
    duration_s: float
    rate_hz: float = 500.0
    gains: PDGains = field(default_factory=lambda: PDGains(kp=20.0, kd=0.5))
    load: LoadModel = field(default_factory=LoadModel)
    startup_timeout_s: float = 0.5  # the first reply after entering motor mode
    history_s: float = 0.0  # measured history kept, at least the predictor's history_s
    # Worn but unpowered (a demonstration): motor mode with zero commands every cycle, so
    # the drive reports the arm's motion while it applies no torque; no predictor runs.
    unpowered: bool = False
    # When a forecast is put in force: at once ("lead", the paper's) or at its target time
    # ("aligned"); see exoadapt.control.controller.
    reference_timing: ReferenceTiming = "lead"

    def __post_init__(self) -> None:
        if not (self.duration_s > 0 and self.rate_hz > 0):
            raise ValueError("duration_s and rate_hz must be positive")
        check_timing(self.reference_timing)


@dataclass(frozen=True)
class CycleRow:
    """One control cycle in the telemetry (times in s on the loop's clock from its start)."""

    cycle: int
    t: float
    wall_time: float  # the pacer's stamp (epoch s; lockstep: simulated), as the CAN log's
    q: float  # rad, measured (NaN before the first reply)
    dq: float  # rad/s
    torque_measured: float  # N m
    temperature_c: float
    error_code: int
    telemetry_age_s: float  # NaN without telemetry
    q_reference: float  # rad, as commanded (rate-limited); q before a prediction; NaN unpowered
    # The forecast made in this cycle (NaN in the others) and the time it is meant for (s
    # from the start, the loop's clock): the forecast error is it against the angle later
    # measured at that time, whatever the reference timing.
    forecast: float
    forecast_target_t: float
    command_position: float
    command_kp: float
    command_kd: float
    command_torque: float  # the feed-forward, N m (gravity compensation)
    torque_commanded: float  # what the drive applies at the measured state, N m
    torque_allowed: float  # the bound in force, N m: the thermal budget's, times the start ramp
    limited: str  # the clamps limit_command made, ";"-joined ("" when none)
    compute_s: float  # from the cycle's start to the command on the bus
    status: str  # "run", or the stop reason


@dataclass(frozen=True)
class SessionResult:
    cycles: int
    stop: Verdict  # why it ended (END_OF_SESSION for a complete session)
    stop_time_s: float  # the loop clock, from the start
    missed_deadlines: int
    periods_s: tuple[float, ...] = ()
    compute_s: tuple[float, ...] = ()
    stopped_cleanly: bool = True  # the exit frame went out
    stop_failure: str = ""  # why it did not ("" when it did)


def measured_columns(telemetry: Telemetry | None, now: float) -> dict[str, float]:
    """A row's measured columns from the newest telemetry at ``now`` (NaN, and error code
    -1, before the first reply)."""
    if telemetry is None:
        return {
            "q": math.nan,
            "dq": math.nan,
            "torque_measured": math.nan,
            "temperature_c": math.nan,
            "error_code": -1,
            "telemetry_age_s": math.nan,
        }
    reply = telemetry.reply
    return {
        "q": reply.position,
        "dq": reply.velocity,
        "torque_measured": reply.torque,
        "temperature_c": reply.temperature_c,
        "error_code": reply.error_code,
        "telemetry_age_s": now - telemetry.received_at,
    }


class ControlLoop:
    """Runs one session on ``driver``; ``record`` receives each ``CycleRow``."""

    def __init__(
        self,
        driver: MotorDriver,
        device: Device,
        predictor: Predictor | None,
        settings: LoopSettings,
        record: Callable[[CycleRow], None],
        monitor: SafetyMonitor | None = None,
        pacer: Pacer | None = None,
        budget: ThermalBudget | None = None,
    ) -> None:
        """``budget``: the motor's thermal budget as the session starts (a state carried
        from the sessions before, ``exoadapt.control.thermal``); None: a cold motor."""
        self.driver = driver
        self.device = device
        self.settings = settings
        self.record = record
        self.monitor = monitor or SafetyMonitor(device)
        self.pacer = pacer or RealTime()
        self.clock = self.pacer.now
        if predictor is None and not settings.unpowered:
            raise ValueError("an assisted session needs a predictor")
        self.budget = budget or ThermalBudget(device.limits)
        self.predictor = predictor or _Unpowered()
        self.reference = Reference.for_rate(
            self.predictor.rate_hz, getattr(self.predictor, "horizon_s", None)
        )
        # Only what the predictor reads: the history becomes an array at every prediction.
        kept_s = max(settings.history_s, self.predictor.history_s)
        keep = max(2, math.ceil(kept_s * settings.rate_hz) + 2)
        self._history = MeasuredHistory(keep)
        self._first_reply_at: float | None = None  # the start ramp's origin
        self._ramped = False  # the start ramp is over
        self._start_checked = False  # the first reference was within reach of the arm
        self._commanded: tuple[float, float] | None = None  # (time, reference) last sent
        # In simulated time the loop cannot stall: no watchdog.
        self.watchdog = (
            Watchdog(device.limits.watchdog_s, self._watchdog_fired)
            if self.pacer.real_time
            else None
        )

    def _watchdog_fired(self) -> None:
        self.monitor.trip(self.clock(), StopReason.WATCHDOG, "the control loop stalled")
        self.driver.stop_motor()

    def run(self) -> SessionResult:
        settings = self.settings
        period = 1.0 / settings.rate_hz
        predictor_period = 1.0 / self.predictor.rate_hz
        start = self.clock()
        self.monitor.start(start)
        cycle, missed = 0, 0
        periods: list[float] = []
        computes: list[float] = []
        verdict: Verdict | None = None
        try:
            try:
                self.driver.enter()
                # A zero command asks for the first reply; no torque until the loop decides one.
                self.driver.command(MITCommand.zero())
            except SEND_ERRORS as error:
                verdict = self.monitor.trip(
                    self.clock(), StopReason.SEND_FAILURE, f"motor mode not entered: {error}"
                )
            else:
                self.pacer.await_reply(self.driver, settings.startup_timeout_s)
            if self.watchdog is not None:
                self.watchdog.start()
            next_deadline = self.clock()
            next_prediction = next_deadline
            last_start: float | None = None
            while verdict is None:
                now = self.clock()
                if last_start is not None:
                    periods.append(now - last_start)
                last_start = now
                computing = time.perf_counter()  # real seconds, also in simulated time
                cycle_verdict, row, command = self._cycle(cycle, now, start, next_prediction)
                if now >= next_prediction:
                    next_prediction += predictor_period * max(
                        1, math.floor((now - next_prediction) / predictor_period) + 1
                    )
                if cycle_verdict.stop:
                    verdict = cycle_verdict
                    self.record(row)
                    break
                if now - start >= settings.duration_s:
                    verdict = Verdict(None, END_OF_SESSION, now)
                    self.record(replace(row, status=END_OF_SESSION))
                    break
                assert command is not None
                try:
                    self.driver.command(command)
                except SEND_ERRORS as error:
                    verdict = self.monitor.trip(
                        now, StopReason.SEND_FAILURE, f"the command could not be sent: {error}"
                    )
                    self.record(replace(row, status=str(verdict.reason)))
                    break
                compute = time.perf_counter() - computing
                computes.append(compute)
                self.record(replace(row, compute_s=compute))
                if self.watchdog is not None:
                    self.watchdog.kick()
                cycle += 1
                next_deadline += period
                left = next_deadline - self.clock()
                if left <= 0:
                    missed += 1
                    if left < -period:  # far behind: do not try to catch up in a burst
                        next_deadline = self.clock()
                self.pacer.wait_until(next_deadline)
            self._stop(verdict, cycle + 1, start)
        except BaseException as error:
            self.driver.stop_motor()
            self.monitor.trip(self.clock(), StopReason.LOOP_FAILURE, f"the loop raised {error!r}")
            raise
        finally:
            if self.watchdog is not None:
                self.watchdog.stop()
            if self.driver.stopped_at is None:  # a backstop: every way out above stops
                self.driver.stop_motor()
            self.pacer.settle()
        assert verdict is not None
        return SessionResult(
            cycles=cycle,
            stop=verdict,
            stop_time_s=(verdict.time_s if verdict.time_s is not None else self.clock()) - start,
            missed_deadlines=missed,
            periods_s=tuple(periods),
            compute_s=tuple(computes),
            stopped_cleanly=self.driver.stopped_at is not None,
            stop_failure="" if self.driver.stopped_at is not None else self.driver.stop_failure,
        )

    def _stop(self, verdict: Verdict, cycle: int, start: float) -> None:
        """The stop decided by ``verdict``: damped for ``stop.damped_s`` (its cycles
        recorded as ``damping`` rows), then the clean stop; limp at once where damping
        could not help (``LIMP_AT_ONCE``, an unpowered session, a damped command that
        cannot be sent)."""
        stop = self.device.stop
        damp = (
            stop.damped_s > 0
            and stop.damping_kd > 0
            and not self.settings.unpowered
            and verdict.reason not in LIMP_AT_ONCE
        )
        if damp:
            damped = MITCommand(position=0.0, velocity=0.0, kp=0.0, kd=stop.damping_kd, torque=0.0)
            period = 1.0 / self.settings.rate_hz
            began = deadline = self.clock()
            while self.driver.stopped_at is None:  # the watchdog may have stopped it already
                try:
                    self.driver.command(damped)
                except SEND_ERRORS as error:
                    log.error("damped stop: %s; the motor goes limp", error)
                    break
                if self.watchdog is not None:
                    self.watchdog.kick()
                deadline += period
                self.pacer.wait_until(deadline)
                self.record(self._damping_row(cycle, self.clock(), start, damped))
                cycle += 1
                if self.clock() - began >= stop.damped_s - 1e-9:
                    break
        self.driver.stop_motor()  # its outcome is the driver's stopped_at and stop_failure

    def _damping_row(self, cycle: int, now: float, start: float, damped: MITCommand) -> CycleRow:
        telemetry = self.driver.latest()
        reply = telemetry.reply if telemetry else None
        torque = commanded_torque(damped, 0.0, reply.velocity) if reply else math.nan
        return CycleRow(
            cycle=cycle,
            t=now - start,
            wall_time=self.pacer.stamp(),
            **measured_columns(telemetry, now),
            q_reference=math.nan,
            forecast=math.nan,
            forecast_target_t=math.nan,
            command_position=damped.position,
            command_kp=damped.kp,
            command_kd=damped.kd,
            command_torque=damped.torque,
            torque_commanded=torque,
            torque_allowed=math.nan,
            limited="",
            compute_s=math.nan,
            status=DAMPING,
        )

    def _cycle(
        self, cycle: int, now: float, start: float, next_prediction: float
    ) -> tuple[Verdict, CycleRow, MITCommand | None]:
        telemetry = self.driver.latest()
        reply = telemetry.reply if telemetry else None
        q = reply.position if reply else math.nan
        dq = reply.velocity if reply else math.nan
        if reply is not None:
            assert telemetry is not None
            if (
                self._history.newest_time is None
                or telemetry.received_at > self._history.newest_time
            ):
                self._history.append(telemetry.received_at, q, dq)
        newest = self.reference.latest
        newest_sample = self._history.newest_time
        timing = self.settings.reference_timing
        fresh = newest_sample is not None and (
            newest is None or command_time(newest_sample, self.predictor, timing) > newest[0]
        )
        # No new sample since the last prediction: nothing to predict from (the reference
        # holds; stale telemetry is the monitor's to stop for).
        forecast: Forecast | None = None
        if now >= next_prediction and fresh and not self.settings.unpowered:
            history = self._history.samples()
            try:
                forecast = step_predictor(
                    self.predictor,
                    self.reference,
                    history[:, 0],
                    history[:, 1],
                    history[:, 2],
                    timing,
                )
            except PredictorFailure as error:
                self.monitor.report_predictor_failure(now, str(error))
        predicted = True
        try:
            q_reference = self.reference.sample(now)
        except NoReference:
            q_reference, predicted = q, False  # before the first prediction: hold the arm
        if reply is not None and self._first_reply_at is None:
            self._first_reply_at = now
            self._check_idle_temperature(now, reply)
        if reply is not None and predicted and not self._start_checked:
            self._check_start(now, q, q_reference)
        ramp = self._ramp(now)
        allowed = self.budget.allowed() * ramp  # the bound in force, the start ramp's too
        command: MITCommand | None = None
        limited: list[str] = []
        torque = math.nan
        if reply is not None and self.settings.unpowered:
            command, torque, q_reference = MITCommand.zero(), 0.0, math.nan
        elif reply is not None:
            try:
                q_reference, rate_limited = self._rate_limited(now, q_reference, q)
                gains = self.settings.gains
                if ramp < 1.0:
                    gains = PDGains(gains.kp * ramp, gains.kd * ramp)
                wanted = control_command(q, dq, q_reference, gains, self.settings.load)
                command, limited = limit_command(wanted, q, dq, self.device.limits, allowed)
                if rate_limited:
                    limited.insert(0, rate_limited)
                torque = commanded_torque(command, q, dq)
                self._commanded = (now, q_reference)
            except (NonFiniteInput, ValueError) as error:
                self.monitor.trip(now, StopReason.NON_FINITE_COMMAND, str(error))
                command = None
        verdict = self.monitor.check(
            now, reply, telemetry.received_at if telemetry else None, command
        )
        if verdict.ok and command is None:  # no telemetry yet, within the start-up grace
            command = MITCommand.zero()
            torque = 0.0
        if verdict.ok:
            # The winding heats with the torque the drive delivers: its measurement where
            # the reply carries one, else what was commanded.
            measured = reply.torque if reply is not None else math.nan
            heating = measured if math.isfinite(measured) else torque
            self.budget.add(heating, 1.0 / self.settings.rate_hz)
        sent = command or MITCommand.zero()
        row = CycleRow(
            cycle=cycle,
            t=now - start,
            wall_time=self.pacer.stamp(),
            **measured_columns(telemetry, now),
            q_reference=q_reference,
            forecast=forecast.q if forecast else math.nan,
            forecast_target_t=forecast.target_s - start if forecast else math.nan,
            command_position=sent.position,
            command_kp=sent.kp,
            command_kd=sent.kd,
            command_torque=sent.torque,
            torque_commanded=torque,
            torque_allowed=allowed,
            limited=";".join(limited),
            compute_s=math.nan,
            status=(RAMP if ramp < 1.0 else "run") if verdict.ok else str(verdict.reason),
        )
        return verdict, row, command

    # --- The guarded start ------------------------------------------------------------
    def _ramp(self, now: float) -> float:
        """The start ramp's fraction of the full torque limit and gains at ``now``: 0
        before the first reply, then linear to 1 over ``start.ramp_s``."""
        if self._ramped:
            return 1.0
        if self._first_reply_at is None:
            return 0.0
        ramp_s = self.device.start.ramp_s
        fraction = 1.0 if ramp_s <= 0 else max(0.0, (now - self._first_reply_at) / ramp_s)
        if fraction >= 1.0:
            self._ramped = True  # for good: the ramp is the start's alone
            return 1.0
        return fraction

    def _check_idle_temperature(self, now: float, reply: MotorReply) -> None:
        idle = self.device.start.idle_temperature_c
        if math.isfinite(reply.temperature_c) and not (
            idle.low <= reply.temperature_c <= idle.high
        ):
            self.monitor.trip(
                now,
                StopReason.IMPLAUSIBLE_TEMPERATURE,
                f"the motor reads {reply.temperature_c:.1f} degC at start, outside the "
                f"plausible idle range [{idle.low:g}, {idle.high:g}] degC: a motor still hot, "
                f"or a wrong temperature_offset_c ({self.device.temperature_offset_c:g}) "
                "for this unit in the device file",
            )

    def _check_start(self, now: float, q: float, q_reference: float) -> None:
        """The first reference against the measured angle: too far is refused."""
        self._start_checked = True
        bound = self.device.start.max_mismatch_rad
        if math.isfinite(q) and math.isfinite(q_reference) and abs(q_reference - q) > bound:
            self.monitor.trip(
                now,
                StopReason.START_MISMATCH,
                f"refused to start: the first reference {q_reference:.3f} rad is "
                f"{abs(q_reference - q):.3f} rad from the arm at {q:.3f} rad "
                f"(start.max_mismatch_rad {bound:g})",
            )

    def _rate_limited(self, now: float, q_reference: float, q: float) -> tuple[float, str]:
        """``q_reference`` moved from the last commanded one by at most
        ``start.reference_rate_rad_s`` times the time since; the first starts at ``q``.
        With why, when it had to be moved ("" otherwise)."""
        if not math.isfinite(q_reference):
            return q_reference, ""  # the limiter refuses it, naming it
        last_t, last = self._commanded or (now, q)
        step = self.device.start.reference_rate_rad_s * max(0.0, now - last_t)
        moved = min(max(q_reference, last - step), last + step)
        if moved == q_reference:
            return q_reference, ""
        return moved, f"{REFERENCE_RATE_LIMITED}: {q_reference:.4g} -> {moved:.4g} rad"
