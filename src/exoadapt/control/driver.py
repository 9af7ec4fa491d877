"""The AK60-6 driver on a python-can bus: the same code on ``socketcan`` and on the
emulator's ``virtual`` bus.

One ``can.Notifier`` per bus runs the receive thread. Its listener never raises (an
exception there would end the thread and with it all telemetry): a frame that does not
parse is counted and kept as the last error, and the loop sees it only through stale
telemetry. Every frame sent and received can also go to a traffic log (a ``can.Listener``
with a ``log_sent`` method, e.g. ``exoadapt.control.telemetry.CanTrafficLog``).

Receiving is strict: the bus gets a filter for this motor's reply id alone (in the kernel
on ``socketcan``, in python-can on ``virtual``), so another node's frames never reach the
listener, nor the traffic log; error and remote frames, which a filter on the id lets
through, are dropped and counted as malformed, as is any frame that is not this motor's
reply. None of them is telemetry, so none resets the staleness timer.

Every send has a timeout (the device file's ``stop.send_timeout_s``): a full transmit
queue or a bus-off raises instead of blocking the loop, or a watchdog's stop behind it.

``stop_motor`` is the clean stop: a zero command (no torque, no stiffness), then the exit
frame, each retried for ``stop.retry_s`` (a bus-off recovers within ``restart-ms``). It may
be called from any thread (the watchdog's, a signal path, the loop) and more than once; a
failing zero command does not keep it from trying the exit frame. ``stopped_at`` is set
only when the exit frame went out; a stop that could not send it says so in its
``StopOutcome`` and in ``stop_failure``.

On ``socketcan`` a received frame's timestamp is the kernel's receive time, and the
telemetry's age counts from it (``frame_timestamps``), so a reply that waited in a queue is
as old as it is; the virtual bus stamps frames when sent, so there the age counts from when
the listener parsed it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can

from exoadapt.control.device import Device
from exoadapt.control.protocol import (
    Frame,
    MalformedFrame,
    MITCommand,
    MotorReply,
    command_frame,
    enter_frame,
    exit_frame,
    parse_reply,
    reply_arbitration_id,
    zero_frame,
)

log = logging.getLogger(__name__)

RETRY_PAUSE_S = 0.001  # between two tries of a stop frame


@dataclass(frozen=True)
class Telemetry:
    """The newest reply and when it arrived (the driver's clock, seconds)."""

    reply: MotorReply
    received_at: float
    sequence: int  # replies parsed so far, this one included


@dataclass(frozen=True)
class ListenerHealth:
    replies: int
    malformed: int
    last_error: str  # "" while none


@dataclass(frozen=True)
class StopOutcome:
    """What a stop sent: ``sent`` when the exit frame went out; ``failures`` names every
    frame that did not, after its retries."""

    sent: bool
    failures: tuple[str, ...] = ()


def to_message(frame: Frame, timestamp: float | None = None) -> can.Message:
    return can.Message(
        arbitration_id=frame.arbitration_id,
        data=frame.data,
        is_extended_id=frame.is_extended_id,
        timestamp=time.time() if timestamp is None else timestamp,
        is_rx=False,
    )


def reply_filter(device: Device) -> dict[str, Any]:
    """The python-can filter that passes this motor's replies alone (``can_filters``)."""
    extended = device.protocol.extended_id
    return {
        "can_id": reply_arbitration_id(device),
        "can_mask": 0x1FFFFFFF if extended else 0x7FF,
        "extended": extended,
    }


def to_frame(message: can.Message) -> Frame:
    return Frame(message.arbitration_id, bytes(message.data), bool(message.is_extended_id))


class _ReplyListener(can.Listener):
    """Parses replies into the driver's telemetry; never raises."""

    def __init__(self, driver: MotorDriver) -> None:
        self._driver = driver

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame:  # never telemetry, whatever the bytes
            kind = "error" if msg.is_error_frame else "remote"
            self._driver._note_error(f"{kind} frame 0x{msg.arbitration_id:X} dropped")
            return
        try:
            self._driver._on_frame(to_frame(msg), msg.timestamp)
        except Exception as error:  # raising here would end the receive thread
            self._driver._note_error(f"{type(error).__name__}: {error}")

    def on_error(self, exc: Exception) -> None:  # the bus itself failed to read
        self._driver._note_error(f"bus error: {exc}")


class MotorDriver:
    """Commands and telemetry of one AK60-6 on ``bus`` (which the caller owns)."""

    def __init__(
        self,
        bus: can.BusABC,
        device: Device,
        traffic_log: Any | None = None,
        clock: Callable[[], float] = time.monotonic,
        threaded: bool = True,
        stamp: Callable[[], float] = time.time,
        frame_timestamps: bool = False,
    ) -> None:
        """``threaded``: a Notifier receives in its own thread (real time); False: nothing
        is received until ``poll()`` (a lockstep simulation, where the caller's thread
        alone moves time). ``stamp``: the timestamp of a frame sent (the epoch time; a
        lockstep simulation's own time, so its traffic log is in simulated time).
        ``frame_timestamps``: a received frame's timestamp is its receive time on the
        ``stamp`` clock (socketcan's kernel stamps), and its telemetry is that old."""
        self.bus = bus
        self.device = device
        bus.set_filters([reply_filter(device)])
        self.clock = clock
        self.stamp = stamp
        self.frame_timestamps = frame_timestamps
        self._traffic_log = traffic_log
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._stop_lock = threading.Lock()  # one stop at a time (the loop's, the watchdog's)
        self._telemetry: Telemetry | None = None
        self._replies = 0
        self._malformed = 0
        self._last_error = ""
        self._new_reply = threading.Condition(self._lock)
        self._listeners: list[can.Listener] = [_ReplyListener(self)]
        if traffic_log is not None:
            self._listeners.append(traffic_log)
        self._notifier = can.Notifier(bus, self._listeners, timeout=0.01) if threaded else None
        self.stopped_at: float | None = None  # when stop_motor sent its exit frame
        self.stop_failure = ""  # why the last stop could not send its exit frame

    # --- Receiving --------------------------------------------------------------------
    def _on_frame(self, frame: Frame, timestamp: float | None = None) -> None:
        try:
            reply = parse_reply(frame, self.device)
        except MalformedFrame as error:
            self._note_error(
                f"malformed frame 0x{frame.arbitration_id:X} [{frame.data.hex()}]: {error}"
            )
            return
        now = self.clock()
        if self.frame_timestamps and timestamp:  # how long it waited before it was parsed
            now -= max(0.0, self.stamp() - timestamp)
        with self._lock:
            self._replies += 1
            self._telemetry = Telemetry(reply, now, self._replies)
            self._new_reply.notify_all()

    def _note_error(self, message: str) -> None:
        with self._lock:
            self._malformed += 1
            self._last_error = message

    def poll(self) -> int:
        """Receive every frame waiting on the bus now, in this thread (``threaded=False``);
        how many."""
        if self._notifier is not None:
            raise RuntimeError("poll() is for a driver without a receive thread")
        count = 0
        while (message := self.bus.recv(timeout=0.0)) is not None:
            for listener in self._listeners:
                listener.on_message_received(message)
            count += 1
        return count

    def latest(self) -> Telemetry | None:
        with self._lock:
            return self._telemetry

    def health(self) -> ListenerHealth:
        with self._lock:
            return ListenerHealth(self._replies, self._malformed, self._last_error)

    def wait_for_reply(self, after_sequence: int, timeout_s: float) -> Telemetry | None:
        """The first telemetry newer than ``after_sequence`` within ``timeout_s``, else None."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while self._telemetry is None or self._telemetry.sequence <= after_sequence:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._new_reply.wait(left)
            return self._telemetry

    # --- Sending ----------------------------------------------------------------------
    def send(self, frame: Frame) -> None:
        """Send ``frame`` within ``stop.send_timeout_s``; raises what the bus raises."""
        message = to_message(frame, self.stamp())
        with self._send_lock:
            self.bus.send(message, timeout=self.device.stop.send_timeout_s)
            if self._traffic_log is not None:
                self._traffic_log.log_sent(message)

    def send_retried(self, frame: Frame, what: str) -> str | None:
        """Send ``frame``, trying again for ``stop.retry_s`` while the bus refuses it; None
        when it went out, else why not (also logged as an error)."""
        retry_s = self.device.stop.retry_s
        deadline = time.monotonic() + retry_s
        tries = 0
        while True:
            tries += 1
            try:
                self.send(frame)
                return None
            except Exception as error:  # can.CanError, OSError: whatever the bus raises
                last = f"{type(error).__name__}: {error}"
            if time.monotonic() >= deadline:
                failure = f"{what} not sent in {tries} tries over {retry_s:g} s ({last})"
                log.error("stop: %s", failure)
                return failure
            time.sleep(RETRY_PAUSE_S)

    def enter(self) -> None:
        self.send(enter_frame(self.device))

    def exit(self) -> None:
        self.send(exit_frame(self.device))

    def zero(self) -> None:
        """Set the current position as zero. The drive is deaf for 0.5 to 1.5 s after:
        zero before enabling, then wait (``hardware/BRINGUP.md``)."""
        self.send(zero_frame(self.device))

    def command(self, command: MITCommand) -> None:
        self.send(command_frame(command, self.device))

    def stop_motor(self) -> StopOutcome:
        """The clean stop: zero command, then exit motor mode, each retried; safe to call
        again (it sends both again). ``stopped_at`` is set when the exit frame went out."""
        with self._stop_lock:
            zero_command = command_frame(MITCommand.zero(), self.device)
            zero = self.send_retried(zero_command, "the zero command")
            exit_failure = self.send_retried(exit_frame(self.device), "the exit frame")
            failures = tuple(failure for failure in (zero, exit_failure) if failure is not None)
            sent = exit_failure is None
            with self._lock:
                if sent and self.stopped_at is None:
                    self.stopped_at = self.clock()
                if exit_failure is not None:
                    self.stop_failure = exit_failure
                    log.critical(
                        "THE MOTOR MAY STILL BE IN MOTOR MODE: %s; cut its power with the "
                        "hardware e-stop",
                        self.stop_failure,
                    )
            return StopOutcome(sent, failures)

    def close(self) -> None:
        """Stop the receive thread (the bus stays the caller's)."""
        if self._notifier is not None:
            self._notifier.stop()
