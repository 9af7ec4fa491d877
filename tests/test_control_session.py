"""The session runner on the emulator, by fault injection: every fault begins the stop (the
damped stop, or limp at once where ``LIMP_AT_ONCE`` says) within three control periods of
its onset, counted in control cycles and measured on the traffic log, and ends it with the
clean stop (a zero command, then the exit frame), with the telemetry up to the fault on
disk; a SIGKILLed session keeps what it recorded."""

from __future__ import annotations

import itertools
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pandas as pd
import pytest
from can.interfaces.virtual import VirtualBus

from exoadapt.control.controller import ReplayPredictor
from exoadapt.control.device import read_device
from exoadapt.control.driver import MotorDriver
from exoadapt.control.emulator import SIMULATED_EPOCH_S, Corruption, MotorEmulator
from exoadapt.control.protocol import MITCommand, MotorReply, pack_command, reply_frame
from exoadapt.control.runner import SessionPaths, SessionRequest, run_session
from exoadapt.control.safety import LIMP_AT_ONCE, EStop
from exoadapt.control.session import DAMPING, ControlLoop, LoopSettings
from exoadapt.control.telemetry import read_can_log, read_completion, read_telemetry
from exoadapt.errors import InputError
from exoadapt.paths import REPO_ROOT
from exoadapt.retarget.contract import elbow_table_of

# The loop runs at 50 Hz here with the device file's timeouts scaled to it (two periods for
# stale telemetry, three for the watchdog, as the file sets them for 500 Hz): the claims
# are in control periods, and a busy 2-core test machine stalls for tens of ms now and then,
# which at 500 Hz would stop a healthy session. benchmarks/bench_control_loop.py measures
# the loop at 500 Hz.
RATE_HZ = 50.0
PERIOD_S = 1.0 / RATE_HZ
STOP_WITHIN_CYCLES = 3
_channels = itertools.count()


def scaled_device(firmware: str = "v2"):
    """The device file's, its timeouts scaled to RATE_HZ (as the runner does)."""
    return read_device(firmware=firmware).at_rate(RATE_HZ)


@pytest.fixture
def replay(tmp_path) -> Path:
    t = np.arange(0, 20, 0.01)
    q = 1.0 + 0.3 * np.sin(2 * np.pi * 0.4 * t)
    path = tmp_path / "replay.parquet"
    elbow_table_of(t, q).to_parquet(path)
    return path


def request(tmp_path: Path, replay: Path, **changes) -> SessionRequest:
    values = {
        "subject": "S01",
        "task": "fault",
        "out": tmp_path / "session",
        "replay": replay,
        "channel": f"session-test-{os.getpid()}-{next(_channels)}",
        "duration_s": 3.0,
        "rate_hz": RATE_HZ,
        **changes,
    }
    return SessionRequest(**values)


class Injector:
    """Injects a fault into the running emulator after ``delay_s`` and notes when."""

    def __init__(self, inject, delay_s: float = 0.6) -> None:
        self.inject = inject
        self.delay_s = delay_s
        self.at: float | None = None  # time.time() of the injection
        self._timer: threading.Timer | None = None

    def __call__(self, emulator: MotorEmulator) -> None:
        def fire() -> None:
            self.inject(emulator)
            self.at = time.time()

        self._timer = threading.Timer(self.delay_s, fire)
        self._timer.start()

    def cancel(self) -> None:
        if self._timer is not None:
            self._timer.cancel()


def clean_stop_time(paths: SessionPaths, device) -> float:
    """The wall time of the first exit frame sent, checking a zero command came just before."""
    frames = read_can_log(paths.can_log).frames
    sent = [f for f in frames if not f.is_rx]
    zero = pack_command(MITCommand.zero(), device.protocol)
    for previous, frame in itertools.pairwise(sent):
        if bytes(frame.data) == device.protocol.exit:
            assert bytes(previous.data) == zero, "the exit frame must follow a zero command"
            return frame.timestamp
    raise AssertionError("no exit frame was sent")


def damped_command(device) -> MITCommand:
    return MITCommand(0.0, 0.0, 0.0, device.stop.damping_kd, 0.0)


def stop_began(paths: SessionPaths, device, after: float) -> float:
    """The wall time of the first stop frame (damped or zero command) sent after ``after``."""
    stops = {pack_command(c, device.protocol) for c in (damped_command(device), MITCommand.zero())}
    for frame in read_can_log(paths.can_log).frames:
        if not frame.is_rx and frame.timestamp >= after and bytes(frame.data) in stops:
            return frame.timestamp
    raise AssertionError("no stop frame was sent")


def split_stop(telemetry: pd.DataFrame, device, reason: str) -> pd.DataFrame:
    """The rows up to the stop's own, checking those after it: the damped stop's, held for
    ``stop.damped_s`` (none where the motor goes limp at once)."""
    damping = telemetry["status"] == DAMPING
    decided = telemetry[~damping]
    assert decided["status"].iloc[-1] == reason
    assert decided["status"].iloc[:-1].isin(["ramp", "run"]).all()
    assert damping.sum() == 0 or damping.iloc[len(decided) :].all()  # only after the stop
    if reason in LIMP_AT_ONCE:
        assert not damping.any()
    else:
        held = damping.sum() / device.limits.control_rate_hz
        assert held == pytest.approx(device.stop.damped_s, abs=2 / device.limits.control_rate_hz)
        rows = telemetry[damping]
        assert (rows["command_kp"] == 0).all() and (rows["command_kd"] > 0).all()
    return decided


def assert_stopped_cleanly(summary, paths, device, onset: float, reason: str) -> dict:
    assert summary["stop_reason"] == reason, summary["stop_message"]
    assert summary["stopped_cleanly"] and summary["stop_failure"] == ""
    telemetry = read_telemetry(paths.telemetry)
    assert read_completion(paths.telemetry) is not None
    decided = split_stop(telemetry, device, reason)
    after = decided[decided["wall_time"] > onset]
    assert 1 <= len(after) <= STOP_WITHIN_CYCLES + 1, len(after)  # the stop's own row too
    assert (decided["wall_time"] < onset).sum() > 10  # what came before is on disk
    began = stop_began(paths, device, onset)
    assert began <= clean_stop_time(paths, device)
    return {"cycles": len(after) - 1, "stop_ms": (began - onset) * 1e3}


# Faults other than the bus's own are tested with a stale-telemetry limit this long: the
# emulator answers from a thread of the test's process, and on a loaded machine one reply
# can come 45 ms late, which the device file's 2 periods (40 ms) rightly stop for, before
# the fault under test is injected.
UNRELATED_REPLY_TIMEOUT_S = 10 * PERIOD_S


def run_with(tmp_path, replay, inject, reason, firmware="v2", **changes):
    device = scaled_device(firmware)
    if reason not in ("stale_telemetry", "no_telemetry"):
        changes.setdefault("reply_timeout_s", UNRELATED_REPLY_TIMEOUT_S)
    injector = Injector(inject)
    try:
        summary = run_session(
            request(tmp_path, replay, **changes), emulator_setup=injector, device=device
        )
    finally:
        injector.cancel()
    assert injector.at is not None, f"the session ended before the fault: {summary}"
    measured = assert_stopped_cleanly(
        summary, SessionPaths(tmp_path / "session"), device, injector.at, reason
    )
    print(f"{reason}: stopped {measured['cycles']} cycles, {measured['stop_ms']:.1f} ms after")
    return measured


def test_a_healthy_session_runs_to_its_end_and_tracks(tmp_path, replay):
    device = scaled_device()
    summary = run_session(request(tmp_path, replay, duration_s=2.0), device=device)
    assert summary["stop_reason"] == "end_of_session"
    telemetry = read_telemetry(SessionPaths(tmp_path / "session").telemetry)
    decided = split_stop(telemetry, device, "end_of_session")
    assert len(decided) == summary["cycles"] + 1
    steady = decided[decided["t"] > 0.5]
    error = np.degrees(np.sqrt(np.mean((steady["q"] - steady["q_reference"]) ** 2)))
    assert error < 5.0, f"tracking RMSE {error:.2f} deg"
    assert clean_stop_time(SessionPaths(tmp_path / "session"), device) > 0


@pytest.mark.parametrize(
    ("name", "inject", "reason"),
    [
        ("dropped", lambda e: e.update_faults(drop_replies=True), "stale_telemetry"),
        (
            "late",
            lambda e: e.update_faults(extra_reply_delay_s=10 * PERIOD_S),
            "stale_telemetry",
        ),
        ("silent", lambda e: e.update_faults(unresponsive=True), "stale_telemetry"),
        *[
            (
                f"corrupt_{kind.value}",
                lambda e, kind=kind: e.update_faults(corruption=kind),
                "stale_telemetry",
            )
            for kind in Corruption
        ],
        ("hot", lambda e: e.update_faults(temperature_c=75.0), "over_temperature"),
    ],
)
def test_a_bus_or_drive_fault_stops_within_three_periods(tmp_path, replay, name, inject, reason):
    run_with(tmp_path, replay, inject, reason)


@pytest.mark.parametrize("firmware", ["v2", "v3"])
def test_each_error_code_stops_within_three_periods(tmp_path, replay, firmware):
    device = scaled_device(firmware)
    for code in sorted(c for c in device.error_codes if c):
        folder = tmp_path / f"code{code}"
        folder.mkdir()
        run_with(
            folder,
            replay,
            lambda e, code=code: e.update_faults(error_code=code),
            "motor_error",
            firmware=firmware,
            duration_s=1.5,
        )


class FailingPredictor:
    """The replay, until ``fail_after_s``; then it raises or returns NaN."""

    history_s = 0.0

    def __init__(self, replay: Path, how: str, fail_after_s: float = 0.6) -> None:
        table = pd.read_parquet(replay)
        self.replay = ReplayPredictor(table["t"], table["elbow_right_rad"], start_s=0.0)
        self.rate_hz = self.replay.rate_hz
        self.how = how
        self.fail_after_s = fail_after_s
        self.started: float | None = None
        self.failed_at: float | None = None

    def predict(self, times, q, dq):
        now = time.monotonic()
        self.started = self.started or now
        if now - self.started > self.fail_after_s:
            self.failed_at = self.failed_at or time.time()
            if self.how == "raise":
                raise RuntimeError("the network is gone")
            return math.nan
        return self.replay.angle_at(times[-1] - self.started + 1 / self.rate_hz)


@pytest.mark.parametrize("how", ["raise", "nan"])
def test_a_failing_predictor_stops_within_three_periods(tmp_path, replay, how):
    device = scaled_device()
    predictor = FailingPredictor(replay, how)
    summary = run_session(request(tmp_path, replay), device=device, predictor=predictor)
    assert predictor.failed_at is not None
    measured = assert_stopped_cleanly(
        summary,
        SessionPaths(tmp_path / "session"),
        device,
        predictor.failed_at - 1e-4,
        "predictor_failure",
    )
    assert measured["cycles"] <= 1  # noticed in the cycle that ran the predictor


def test_a_position_limit_breach_stops(tmp_path, replay):
    device = scaled_device()

    # The human pulls the arm toward 2.8 rad (at most 15 N m, damped), past the soft stop
    # (2.4 rad) and against the assistance.
    def pull(t: float, q: float, dq: float) -> float:
        return min(15.0, 150.0 * (2.8 - q)) - 3.0 * dq

    pushed = Injector(lambda e: e.set_human_torque(pull))
    summary = run_session(request(tmp_path, replay), emulator_setup=pushed, device=device)
    pushed.cancel()
    assert summary["stop_reason"] == "position_out_of_range"
    telemetry = read_telemetry(SessionPaths(tmp_path / "session").telemetry)
    decided = split_stop(telemetry, device, "position_out_of_range")
    limit = device.limits.position.high + 0.05
    beyond = decided.index[decided["q"] > limit]
    assert len(beyond) and beyond[0] == decided.index[-1]  # stopped in the breaching cycle
    assert clean_stop_time(SessionPaths(tmp_path / "session"), device) > 0


def test_the_estop_and_a_stalled_loop_stop_cleanly(tmp_path, replay):
    device = scaled_device()
    estop = EStop()
    injector = Injector(lambda e: estop.trigger("test"))
    summary = run_session(
        request(tmp_path, replay), emulator_setup=injector, estop=estop, device=device
    )
    assert_stopped_cleanly(
        summary, SessionPaths(tmp_path / "session"), device, injector.at, "estop"
    )

    class Stalling(FailingPredictor):
        def predict(self, times, q, dq):
            value = super().predict(times, q, dq)
            if self.failed_at is not None:
                time.sleep(0.2)  # the loop stalls: the watchdog must stop the motor
            return 1.0 if math.isnan(value) else value

    stalling = Stalling(replay, "nan")
    (tmp_path / "stall").mkdir()
    summary = run_session(request(tmp_path / "stall", replay), device=device, predictor=stalling)
    assert summary["stop_reason"] == "watchdog"
    stopped = clean_stop_time(SessionPaths(tmp_path / "stall" / "session"), device)
    assert stopped - stalling.failed_at < 0.2  # the watchdog, not the loop's return, stopped it


def test_a_sigkilled_session_keeps_its_telemetry_and_traffic(tmp_path, replay):
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "exoadapt.control.runner",
        "--subject",
        "S01",
        "--task",
        "kill",
        "--out",
        str(out),
        "--replay",
        str(replay),
        "--duration",
        "60",
        "--rate",
        str(RATE_HZ),
    ]
    child = subprocess.Popen(command, cwd=REPO_ROOT, stderr=subprocess.PIPE)
    paths = SessionPaths(out)
    deadline = time.time() + 30
    while time.time() < deadline and len(list(paths.telemetry.glob("part-*.parquet"))) < 4:
        time.sleep(0.1)
    time.sleep(0.5)
    killed_at = time.time()
    os.kill(child.pid, signal.SIGKILL)
    child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    telemetry = read_telemetry(paths.telemetry)
    assert read_completion(paths.telemetry) is None and not paths.summary.exists()
    assert killed_at - telemetry["wall_time"].iloc[-1] < 1.0
    frames = read_can_log(paths.can_log).frames
    assert killed_at - frames[-1].timestamp < 1.0
    assert len(telemetry) > 50  # 1.5 s at 50 Hz, at least


def test_a_loop_that_raises_stops_the_motor_first(replay):
    device = scaled_device()
    channel = f"session-test-{os.getpid()}-{next(_channels)}"
    emulator = MotorEmulator.virtual(device, channel)
    emulator.plant.reset(1.0)
    emulator.start()
    bus = can.Bus(interface="virtual", channel=channel)
    driver = MotorDriver(bus, device)
    rows = []

    def record(row) -> None:  # a telemetry writer that fails after 20 rows
        if len(rows) == 20:
            raise OSError("disk full")
        rows.append(row)

    table = pd.read_parquet(replay)
    predictor = ReplayPredictor(table["t"], table["elbow_right_rad"], start_s=time.monotonic())
    loop = ControlLoop(driver, device, predictor, LoopSettings(3.0, rate_hz=RATE_HZ), record)
    try:
        with pytest.raises(OSError, match="disk full"):
            loop.run()
        assert driver.stopped_at is not None
        assert loop.monitor.verdict.reason == "loop_failure"
        deadline = time.monotonic() + 2
        while emulator.state().enabled and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not emulator.state().enabled  # the exit frame reached the drive
    finally:
        driver.close()
        bus.shutdown()
        emulator.stop()


def test_a_bad_reference_is_named_and_leaves_no_session(tmp_path, replay):
    table = pd.read_parquet(replay)
    table.loc[100:110, "elbow_right_rad"] = np.nan
    broken = tmp_path / "nan.parquet"
    table.to_parquet(broken)
    with pytest.raises(InputError, match="NaN") as error:
        run_session(request(tmp_path, broken))
    assert str(broken) in str(error.value)
    missing = tmp_path / "missing.parquet"
    with pytest.raises(InputError, match="not found"):
        run_session(request(tmp_path, missing))
    assert not (tmp_path / "session").exists()


@pytest.mark.parametrize(
    ("changes", "cap"),
    [
        ({"kp": 150.0}, "limits.kp_max 100"),  # on any bus
        ({"kd": 6.0}, "limits.kd_max 5"),
        ({"interface": "socketcan", "rate_hz": 50.0}, "hard_caps.min_control_rate_hz 100"),
        ({"interface": "socketcan", "rate_hz": 500.0, "reply_timeout_s": 0.05},
         "hard_caps.reply_timeout_s 0.02"),
    ],
)  # fmt: skip
def test_a_setting_past_a_hard_cap_is_refused_naming_the_cap(tmp_path, replay, changes, cap):
    """Refused before anything is opened: no bus (socketcan does not exist here, so getting
    as far as opening it would fail otherwise), no session folder."""
    with pytest.raises(ValueError, match=cap.replace(".", r"\.")):
        run_session(request(tmp_path, replay, **changes))
    assert not (tmp_path / "session").exists()


def test_the_command_line_cannot_loosen_the_stale_telemetry_limit_on_a_rig(
    tmp_path, replay, caplog
):
    from exoadapt.control.runner import main

    argv = ["--subject", "S01", "--task", "cap", "--out", str(tmp_path / "session"),
            "--replay", str(replay), "--interface", "socketcan",
            "--reply-timeout", "0.5"]  # fmt: skip
    assert main(argv) == 2
    assert "past the cap hard_caps.reply_timeout_s 0.02 s" in caplog.text
    assert not (tmp_path / "session").exists()
    # At the file's own settings, a 100 Hz loop on a rig is within every cap (its timeouts
    # scale to 20 and 30 ms): not refused for a cap.
    from exoadapt.control.device import check_hard_caps

    check_hard_caps(read_device().at_rate(100.0), 20.0, 0.5, real_bus=True)


def test_a_device_file_past_the_motors_datasheet_is_refused(tmp_path):
    import yaml

    document = yaml.safe_load((REPO_ROOT / "hardware" / "ak60_6.yaml").read_text())
    document["limits"]["continuous_torque_nm"] = 4.0  # the AK60-6 is rated 3 N m
    path = tmp_path / "ak60_6.yaml"
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(InputError, match=r"continuous_torque_nm.*rated_torque_nm") as error:
        read_device(path)
    assert str(path) in str(error.value)


# --- Lockstep: the emulator's simulated time, at the real rate ------------------------------
LOCKSTEP_HZ = 500.0
ONSET_S = 0.5  # simulated seconds into the session


def lockstep_request(tmp_path: Path, replay: Path, **changes) -> SessionRequest:
    return request(tmp_path, replay, rate_hz=LOCKSTEP_HZ, timing="lockstep", **changes)


def test_lockstep_sessions_are_reproducible(tmp_path, replay):
    tables = []
    for name in ("a", "b"):
        summary = run_session(lockstep_request(tmp_path / name, replay, duration_s=1.0))
        assert summary["stop_reason"] == "end_of_session"
        assert summary["period_p99_ms"] == pytest.approx(2.0)
        tables.append(read_telemetry(SessionPaths(tmp_path / name / "session").telemetry))
    measured = [c for c in tables[0].columns if c not in ("wall_time", "compute_s")]
    pd.testing.assert_frame_equal(tables[0][measured], tables[1][measured])
    assert (tables[0]["status"] != DAMPING).sum() == 501


LOCKSTEP_FAULTS = [
    ("dropped", lambda e: e.update_faults(drop_replies=True), "stale_telemetry"),
    ("late", lambda e: e.update_faults(extra_reply_delay_s=0.01), "stale_telemetry"),
    ("silent", lambda e: e.update_faults(unresponsive=True), "stale_telemetry"),
    *[
        (f"corrupt_{kind.value}", lambda e, kind=kind: e.update_faults(corruption=kind),
         "stale_telemetry")
        for kind in Corruption
    ],
    ("hot", lambda e: e.update_faults(temperature_c=75.0), "over_temperature"),
    *[
        (f"error_{code}", lambda e, code=code: e.update_faults(error_code=code), "motor_error")
        for code in range(1, 7)
    ],
]  # fmt: skip


@pytest.mark.parametrize(("name", "inject", "reason"), LOCKSTEP_FAULTS)
def test_at_500_hz_in_lockstep_a_fault_stops_within_three_periods(
    tmp_path, replay, name, inject, reason
):
    emulators: list[MotorEmulator] = []
    injected: list[float] = []

    def on_time(now: float) -> None:
        if not injected and now - start[0] >= ONSET_S:
            inject(emulators[0])
            injected.append(now)

    start: list[float] = []

    def setup(emulator: MotorEmulator) -> None:
        emulators.append(emulator)
        start.append(emulator.time_s)

    summary = run_session(
        lockstep_request(tmp_path, replay, duration_s=1.0), emulator_setup=setup, on_time=on_time
    )
    assert summary["stop_reason"] == reason, summary["stop_message"]
    paths = SessionPaths(tmp_path / "session")
    telemetry = read_telemetry(paths.telemetry)
    period = 1.0 / LOCKSTEP_HZ
    onset = injected[0] - start[0]
    decided = split_stop(telemetry, scaled_device().at_rate(LOCKSTEP_HZ), reason)
    stop_t = decided["t"].iloc[-1]
    periods = (stop_t - onset) / period
    assert 0 < periods <= STOP_WITHIN_CYCLES + 1e-6, periods
    assert (decided["t"] < onset).sum() > 200
    sent = [f for f in read_can_log(paths.can_log).frames if not f.is_rx]
    zero = pack_command(MITCommand.zero(), scaled_device().protocol)
    exits = [i for i, f in enumerate(sent) if bytes(f.data) == scaled_device().protocol.exit]
    assert exits and bytes(sent[exits[0] - 1].data) == zero  # zero command, then exit
    assert not emulators[0].state().enabled or name == "silent"  # a silent drive hears nothing
    print(f"{name}: stopped {periods:.0f} periods after the onset")


class RampOracle:
    """Predicts a known straight-line motion ``horizon_s`` after the newest sample."""

    rate_hz = 100.0
    history_s = 0.0

    def __init__(self, horizon_s: float) -> None:
        self.horizon_s = horizon_s

    @staticmethod
    def angle(t: float) -> float:
        return 0.8 + 0.3 * t

    def predict(self, times, q, dq):
        return self.angle(float(times[-1]) + self.horizon_s)


@pytest.mark.parametrize("reference", ["lead", "aligned"])
def test_the_loop_commands_the_forecast_by_its_reference_timing(tmp_path, replay, reference):
    horizon = 0.05
    oracle = RampOracle(horizon)
    summary = run_session(
        lockstep_request(tmp_path, replay, duration_s=1.0, reference=reference),
        predictor=oracle,
    )
    assert summary["stop_reason"] == "end_of_session"
    table = read_telemetry(SessionPaths(tmp_path / "session").telemetry)
    run = table[(table["status"] == "run") & (table["t"] > 0.1)]
    made = table[np.isfinite(table["forecast"])]
    assert len(made) >= 95  # 100 Hz over one second
    np.testing.assert_allclose(made["forecast_target_t"].diff().dropna(), 0.01, atol=1e-9)
    # The oracle runs on the emulator's clock; a row's t counts from the loop's start, and
    # its wall_time is the emulator's time stamped from the simulated epoch.
    now = run["wall_time"].to_numpy() - SIMULATED_EPOCH_S
    lead_s = horizon if reference == "lead" else 0.0
    expected = [oracle.angle(t + lead_s) for t in now]
    np.testing.assert_allclose(run["q_reference"], expected, atol=1e-6)


# --- The stop that gets through, the guarded start, the strict receive filter ---------------
class BusOff(VirtualBus):
    """The session's bus, which goes bus-off on demand: every send refused until it comes
    back (a controller with restart-ms recovers by itself; without, never)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.off_until = -math.inf

    def go_off(self, duration_s: float) -> None:
        self.off_until = time.monotonic() + duration_s

    def send(self, msg, timeout=None):
        if time.monotonic() < self.off_until:
            raise can.CanOperationError("Network is down [Error Code 100]")
        super().send(msg, timeout)


def bus_off_session(tmp_path, replay, off_s: float, **changes):
    """A session whose bus goes off for ``off_s`` 0.6 s in; the summary and the onset."""
    buses: list[BusOff] = []

    def open_bus(request: SessionRequest) -> BusOff:
        buses.append(BusOff(channel=request.channel, preserve_timestamps=True))
        return buses[-1]

    injector = Injector(lambda e: buses[0].go_off(off_s))
    changes.setdefault("reply_timeout_s", UNRELATED_REPLY_TIMEOUT_S)
    try:
        summary = run_session(
            request(tmp_path, replay, **changes),
            emulator_setup=injector,
            device=scaled_device(),
            bus_factory=open_bus,
        )
    finally:
        injector.cancel()
    assert injector.at is not None
    return summary, injector.at


def test_a_bus_off_stops_the_session_and_the_retried_stop_gets_through(tmp_path, replay):
    device = scaled_device()
    summary, onset = bus_off_session(tmp_path, replay, off_s=0.1)
    assert summary["stop_reason"] == "send_failure", summary["stop_message"]
    assert summary["stopped_cleanly"] and summary["stop_failure"] == ""
    paths = SessionPaths(tmp_path / "session")
    split_stop(read_telemetry(paths.telemetry), device, "send_failure")  # limp: no damping
    # The exit frame went out once the bus was back, within the retry time.
    exit_at = clean_stop_time(paths, device)
    assert onset + 0.1 - 0.01 <= exit_at <= onset + 0.1 + device.stop.retry_s


def test_a_stop_that_cannot_get_out_is_reported_and_fails_the_command(
    tmp_path, replay, monkeypatch, caplog
):
    from exoadapt.control import runner

    summaries = []

    def session(request: SessionRequest) -> dict:
        summary, _ = bus_off_session(
            tmp_path, replay, off_s=math.inf, out=request.out, duration_s=request.duration_s
        )
        summaries.append(summary)
        return summary

    monkeypatch.setattr(runner, "run_session", session)
    argv = ["--subject", "S01", "--task", "bus_off", "--out", str(tmp_path / "session"),
            "--replay", str(replay), "--rate", str(RATE_HZ), "--duration", "2"]  # fmt: skip
    assert runner.main(argv) == runner.EXIT_STOP_FAILED
    summary = summaries[0]
    assert not summary["stopped_cleanly"]
    assert summary["stop_failure"].startswith("the exit frame not sent")
    written = SessionPaths(tmp_path / "session")
    assert read_completion(written.telemetry) is not None  # telemetry kept, summary written
    assert '"stopped_cleanly": false' in written.summary.read_text()
    assert "THE MOTOR MAY STILL BE IN MOTOR MODE" in caplog.text
    assert "the stop failed" in caplog.text


def test_a_start_far_from_the_arm_is_refused_before_any_torque(tmp_path, replay):
    emulators: list[MotorEmulator] = []

    def arm_elsewhere(emulator: MotorEmulator) -> None:  # the replay starts at 1.0 rad
        emulators.append(emulator)
        emulator.plant.reset(1.5)

    summary = run_session(
        lockstep_request(tmp_path, replay, duration_s=1.0, load_kg=2.0),
        emulator_setup=arm_elsewhere,
    )
    assert summary["stop_reason"] == "start_mismatch"
    assert "refused to start" in summary["stop_message"]
    assert "start.max_mismatch_rad 0.2" in summary["stop_message"]
    telemetry = read_telemetry(SessionPaths(tmp_path / "session").telemetry)
    assert not (telemetry["status"] == DAMPING).any()  # limp: nothing was applied
    assert (telemetry["torque_commanded"].fillna(0.0).abs() < 1e-9).all()
    assert not emulators[0].state().enabled


def test_the_start_ramps_the_torque_limit_gains_and_reference_rate(tmp_path, replay):
    """The arm 0.15 rad from the replay's start, carrying 2 kg, held by its wearer: the PD
    pull and the gravity feed-forward build over start.ramp_s, never past the ramped bound,
    and the commanded reference slews to the replay at most at start.reference_rate_rad_s."""
    device = read_device()

    def held_elsewhere(emulator: MotorEmulator) -> None:
        emulator.plant.reset(1.15)
        emulator.set_human_torque(lambda t, q, dq: 30.0 * (1.15 - q) - 1.0 * dq)

    summary = run_session(
        lockstep_request(tmp_path, replay, duration_s=1.0, load_kg=2.0),
        emulator_setup=held_elsewhere,
    )
    assert summary["stop_reason"] == "end_of_session"
    telemetry = read_telemetry(SessionPaths(tmp_path / "session").telemetry)
    rows = telemetry[telemetry["status"].isin(["ramp", "run"])]
    first = rows["t"].iloc[0]
    fraction = np.clip((rows["t"] - first) / device.start.ramp_s, 0.0, 1.0)
    ramp = rows["status"] == "ramp"
    assert ramp.iloc[0] and not ramp.iloc[-1]
    assert rows.loc[ramp, "t"].iloc[-1] - first == pytest.approx(device.start.ramp_s, abs=0.003)
    assert (rows["torque_allowed"] <= device.limits.peak_torque_nm * fraction + 1e-9).all()
    assert (rows["torque_commanded"].abs() <= rows["torque_allowed"] + 1e-6).all()
    assert (rows["command_kp"] <= 20.0 * fraction + 1e-9).all()
    assert (rows["command_kd"] <= 0.5 * fraction + 1e-9).all()
    assert rows["torque_commanded"].abs().max() > 1.0  # it did assist, once ramped
    steps = np.abs(np.diff(rows["command_position"].to_numpy()))
    dt = np.diff(rows["t"].to_numpy())
    assert (steps <= device.start.reference_rate_rad_s * dt + 1e-9).all()
    assert rows["limited"].str.contains("reference_rate_limited").any()


def test_a_motor_reading_an_implausible_idle_temperature_is_refused(tmp_path, replay):
    summary = run_session(
        lockstep_request(tmp_path, replay, duration_s=0.5),
        emulator_setup=lambda emulator: emulator.update_faults(temperature_c=-15.0),
    )
    assert summary["stop_reason"] == "implausible_temperature"
    assert "temperature_offset_c (-40)" in summary["stop_message"]


class ForeignNode(threading.Thread):
    """Another node on the motor's bus: every 5 ms an error frame and a remote frame on the
    master id with byte 0 equal to the motor's id, another motor's reply on the master id,
    and a well-formed reply of this motor on another id; each claims the arm at 0.3 rad."""

    def __init__(self, channel: str, device) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.stopping = threading.Event()
        fake = MotorReply(device.motor_id, 0.3, 0.0, 0.0, 30.0, 0)
        data = reply_frame(fake, device).data
        other = reply_frame(fake, replace(device, motor_id=device.motor_id + 1)).data
        self.messages = [
            can.Message(arbitration_id=0, data=data, is_extended_id=False, is_error_frame=True),
            can.Message(arbitration_id=0, is_extended_id=False, is_remote_frame=True, dlc=8),
            can.Message(arbitration_id=0, data=other, is_extended_id=False),
            can.Message(arbitration_id=0x010, data=data, is_extended_id=False),
        ]

    def run(self) -> None:
        while not self.stopping.wait(0.005):
            for message in self.messages:
                self.bus.send(message)

    def stop(self) -> None:
        self.stopping.set()
        self.join()
        self.bus.shutdown()


def test_a_foreign_nodes_frames_are_never_telemetry(tmp_path, replay):
    """The staleness stop fires on time although the bus stays busy with frames that look
    like this motor's (the drive falls silent 0.6 s in)."""
    device = scaled_device()
    nodes: list[ForeignNode] = []
    session = request(tmp_path, replay)

    def start_node(emulator: MotorEmulator) -> None:
        nodes.append(ForeignNode(session.channel, device))
        nodes[0].start()
        silence(emulator)

    silence = Injector(lambda e: e.update_faults(unresponsive=True))
    try:
        summary = run_session(session, emulator_setup=start_node, device=device)
    finally:
        silence.cancel()
        for node in nodes:
            node.stop()
    paths = SessionPaths(tmp_path / "session")
    measured = assert_stopped_cleanly(summary, paths, device, silence.at, "stale_telemetry")
    assert measured["cycles"] <= STOP_WITHIN_CYCLES
    telemetry = read_telemetry(paths.telemetry)
    assert (telemetry["q"].dropna() > 0.5).all()  # never the foreign 0.3 rad
    assert summary["listener"]["malformed"] > 100  # error, remote, another motor's: counted
    # The filter kept the other id from the traffic log too (the log keeps error frames).
    logged = [f for f in read_can_log(paths.can_log).frames if f.is_rx]
    assert logged and all(f.arbitration_id == 0 for f in logged)


def test_the_thermal_budget_carries_from_one_session_to_the_next(tmp_path, replay):
    from exoadapt.control.safety import ThermalBudget, allowed_torque
    from exoadapt.control.thermal import close_budget, read_state, state_path

    limits = read_device().limits
    folder, channel = tmp_path / "thermal", f"thermal-test-{os.getpid()}"
    path = state_path(folder, channel, 1)
    # The motor left most of its budget spent a moment ago.
    close_budget(path, "m", ThermalBudget(limits, mean_square_nm2=8.1), time.time())

    def session(name: str) -> float:
        """The thermal budget's allowed torque as the session began (its second cycle's
        bound over the start ramp's fraction then)."""
        run_session(
            lockstep_request(
                tmp_path / name, replay, duration_s=0.3, channel=channel, thermal_state=folder
            ),
            emulator_setup=lambda e: e.set_human_torque(lambda t, q, dq: 30.0 * (1.0 - q)),
        )
        table = read_telemetry(SessionPaths(tmp_path / name / "session").telemetry)
        fraction = (table["t"].iloc[1] - table["t"].iloc[0]) / read_device().start.ramp_s
        return float(table["torque_allowed"].iloc[1] / fraction)

    assert session("a") == pytest.approx(allowed_torque(8.1, limits), abs=0.05)
    left = read_state(path)
    assert left is not None and left.open_until is None
    assert 7.8 < left.mean_square_nm2 < 8.1  # cooled over the session, barely heated
    second = session("b")
    assert second == pytest.approx(allowed_torque(left.mean_square_nm2, limits), abs=0.05)
    assert second < limits.peak_torque_nm - 2.0  # not a cold motor
    # A session that never closed its state (killed): the next takes the budget as spent.
    path.write_text(path.read_text().replace('"open_until": null', f'"open_until": {time.time()}'))
    assert session("c") == pytest.approx(limits.continuous_torque_nm, abs=0.05)


def test_a_broken_thermal_state_is_named_and_starts_nothing(tmp_path, replay):
    folder = tmp_path / "thermal"
    folder.mkdir()
    request_ = lockstep_request(tmp_path, replay, duration_s=0.5, thermal_state=folder)
    from exoadapt.control.thermal import state_path

    broken = state_path(folder, request_.channel, 1)
    broken.write_text("{not json")
    with pytest.raises(InputError, match="not a thermal state") as error:
        run_session(request_)
    assert str(broken) in str(error.value)
    assert not (tmp_path / "session").exists()
