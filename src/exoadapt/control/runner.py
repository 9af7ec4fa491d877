"""The session command: ``python -m exoadapt.control.runner --help``.

One assisted session of a subject on a task, on a real motor (``--interface socketcan
--channel can0``) or on the emulator (``--interface virtual``: the AK60-6 emulator and its
MuJoCo plant run in this process on python-can's in-process bus). The reference comes
from the meta-learned network (``--model``, adapted at start-up on the wearer's
demonstration ``--demo``, with the dataset's normalisation ``--dataset``) or from a
replayed elbow trajectory (``--replay``; the perfect predictor, for bring-up and the
twin's baseline). Trajectories are retargeted clips' elbow tables (``results/retarget/``).
On the emulator, ``--timing lockstep`` runs the session in the emulator's simulated time
(``exoadapt.control.session.Lockstep``): deterministic and faster than real time.

Writes into ``--out`` as it goes: ``telemetry/`` (Parquet parts, one row per control
cycle, ``exoadapt.control.telemetry``), ``can.log`` (every frame, candump format), and at
the end ``summary.json`` (why it stopped, cycles, timing, whether the stop went out). A session
cut by a crash or SIGKILL keeps its telemetry and traffic up to a quarter second before,
and has no summary. The e-stop is SIGINT or SIGTERM: the damped stop, then limp
(``exoadapt.control.session``). ``--thermal-state`` (default ``rig/thermal`` on a real bus)
keeps the motor's thermal budget from one session to the next
(``exoadapt.control.thermal``).

Exit status: 0 the session ran (whatever stopped it: see the summary), 2 it was refused
(bad input, a setting past a cap), 3 its stop could not send the exit frame: the motor may
still be in motor mode, and only the hardware e-stop removes its power.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np

from exoadapt.control.controller import (
    REFERENCE_TIMINGS,
    ConstantVelocityPredictor,
    HoldPredictor,
    LoadModel,
    PDGains,
    Predictor,
    ReplayPredictor,
    check_timing,
)
from exoadapt.control.device import DEVICE_FILE, Device, check_hard_caps, read_device
from exoadapt.control.driver import MotorDriver
from exoadapt.control.emulator import MotorEmulator
from exoadapt.control.safety import EStop, SafetyMonitor
from exoadapt.control.session import (
    ControlLoop,
    CycleRow,
    Lockstep,
    LoopSettings,
    Pacer,
    RealTime,
    SessionResult,
)
from exoadapt.control.telemetry import CanTrafficLog, TelemetryWriter
from exoadapt.control.thermal import close_budget, open_budget, state_path
from exoadapt.errors import InputError
from exoadapt.io import atomic_write_json
from exoadapt.retarget.contract import read_elbow_table

log = logging.getLogger(__name__)

INTERFACES = ("virtual", "socketcan")
ARMS = ("right", "left")
# References without learning, at the predictor's usual rate.
BASELINES = {"zero_order_hold": HoldPredictor, "constant_velocity": ConstantVelocityPredictor}
BASELINE_RATE_HZ = 100.0
TIMINGS = ("real", "lockstep")
RIG_THERMAL_STATE = Path("rig/thermal")  # a real bus's default --thermal-state
EXIT_REFUSED = 2
EXIT_STOP_FAILED = 3


@dataclass(frozen=True)
class SessionPaths:
    folder: Path

    @property
    def telemetry(self) -> Path:
        return self.folder / "telemetry"

    @property
    def can_log(self) -> Path:
        return self.folder / "can.log"

    @property
    def summary(self) -> Path:
        return self.folder / "summary.json"


@dataclass(frozen=True)
class SessionRequest:
    subject: str
    task: str
    out: Path
    replay: Path | None = None  # an elbow table (t, elbow_<arm>_rad, ...) to replay
    model: Path | None = None  # or a model file, adapted on ``demo``
    demo: Path | None = None  # the wearer's unassisted demonstration (an elbow table)
    dataset: Path = Path("results/dataset")  # its manifest's normalisation and rate
    arm: str = "right"
    interface: str = "virtual"
    channel: str = "exoadapt"
    duration_s: float = 10.0
    rate_hz: float = 500.0
    kp: float = 20.0
    kd: float = 0.5
    load_kg: float = 0.0
    lead_s: float = 0.0
    firmware: str | None = None  # None: the device file's
    reply_timeout_s: float | None = None  # None: the device file's, at this rate
    device_file: Path = DEVICE_FILE
    # "real": wall-clock time; "lockstep": the emulator's simulated time (virtual only),
    # deterministic and faster than real time
    timing: str = "real"
    # Worn but unpowered: zero commands, the motion recorded (a demonstration); needs no
    # reference
    unpowered: bool = False
    # How far ahead the network's reference reaches, in dataset samples (1: the next one)
    horizon_steps: int = 1
    # When a forecast is commanded: at once ("lead", the paper's) or at its target time
    # ("aligned"); exoadapt.control.controller
    reference: str = "lead"
    # Or a reference without learning: "zero_order_hold" or "constant_velocity" (the
    # ablations), forecasting horizon_steps predictor periods ahead
    baseline: str | None = None
    # The folder of the motors' thermal states (exoadapt.control.thermal), carried from
    # session to session; None: the motor is taken as cold (the twin)
    thermal_state: Path | None = None

    def __post_init__(self) -> None:
        if self.interface not in INTERFACES:
            raise ValueError(f"interface must be one of {INTERFACES}, got {self.interface!r}")
        if self.arm not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}, got {self.arm!r}")
        given = [r for r in (self.replay, self.model, self.baseline) if r is not None]
        if len(given) > 1:
            raise ValueError("give one reference: a replay, a model or a baseline, not several")
        if not given and not self.unpowered:
            raise ValueError("an assisted session needs a reference: a replay or a model")
        if self.baseline is not None and self.baseline not in BASELINES:
            raise ValueError(f"baseline must be one of {tuple(BASELINES)}, got {self.baseline!r}")
        if self.timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {self.timing!r}")
        if self.timing == "lockstep" and self.interface != "virtual":
            raise ValueError("lockstep timing simulates the motor: it needs the virtual interface")
        check_timing(self.reference)


def elbow_angles(path: Path, arm: str) -> tuple[np.ndarray, np.ndarray]:
    """(t s, q rad) of one arm of an elbow table, checked finite."""
    table = read_elbow_table(path)
    column = f"elbow_{arm}_rad"
    t, q = table["t"].to_numpy(float), table[column].to_numpy(float)
    if not np.all(np.isfinite(q)):
        raise InputError(path, "the elbow angle has NaN or infinite rows", column)
    return t, q


def request_predictor(request: SessionRequest) -> tuple[Predictor | None, float]:
    """The session's predictor (None for an unpowered one without a reference) and the
    angle (rad) its motion starts from."""
    if request.baseline is not None:
        kind = BASELINES[request.baseline]
        return kind(BASELINE_RATE_HZ, request.horizon_steps / BASELINE_RATE_HZ), 1.0
    if request.replay is None and request.model is None:
        return None, 1.0
    if request.replay is not None:
        t, q = elbow_angles(request.replay, request.arm)
        return ReplayPredictor(t, q, lead_s=request.lead_s, start_s=0.0), float(q[0])
    assert request.model is not None
    demo = None
    if request.demo is not None:
        t, demo = elbow_angles(request.demo, request.arm)
    from exoadapt.control.prediction import NetworkPredictor  # torch: only a model needs it

    predictor = NetworkPredictor.from_files(
        request.model, request.dataset, demo, horizon_steps=request.horizon_steps
    )
    if demo is not None and abs(np.median(np.diff(t)) * predictor.rate_hz - 1) > 0.01:
        raise InputError(request.demo, f"not sampled at the dataset's {predictor.rate_hz} Hz", "t")
    return predictor, float(demo[-1]) if demo is not None else 1.0


def _summary(result: SessionResult, request: SessionRequest, extra: dict[str, Any]) -> dict:
    periods = np.asarray(result.periods_s) * 1e3
    computes = np.asarray(result.compute_s) * 1e3

    def percentile(values: np.ndarray, p: float) -> float | None:
        return round(float(np.percentile(values, p)), 4) if values.size else None

    return {
        "subject": request.subject,
        "task": request.task,
        "interface": request.interface,
        "stop_reason": str(result.stop.reason or result.stop.message),
        "stop_message": result.stop.message,
        "stop_time_s": round(result.stop_time_s, 4),
        "cycles": result.cycles,
        "rate_hz": request.rate_hz,
        "period_p50_ms": percentile(periods, 50),
        "period_p99_ms": percentile(periods, 99),
        "compute_p99_ms": percentile(computes, 99),
        "missed_deadlines": result.missed_deadlines,
        "stopped_cleanly": result.stopped_cleanly,
        "stop_failure": result.stop_failure,
        "settings": {k: str(v) for k, v in dataclasses.asdict(request).items()},
        **extra,
    }


def run_session(
    request: SessionRequest,
    emulator_setup: Callable[[MotorEmulator], None] | None = None,
    estop: EStop | None = None,
    device: Device | None = None,
    predictor: Predictor | None = None,
    on_time: Callable[[float], None] | None = None,
    load: LoadModel | None = None,
    emulator_factory: Callable[[Device, str], MotorEmulator] | None = None,
    bus_factory: Callable[[SessionRequest], can.BusABC] | None = None,
) -> dict:
    """Run ``request``; the summary (also written to ``summary.json``). ``emulator_setup``
    (virtual only) is called with the emulator once it runs, e.g. to inject a fault or to
    put a wearer in it. ``device`` and ``predictor`` replace the device file's and the
    request's reference (tests, other predictors); ``load`` the controller's nominal
    gravity model (a subject's); ``on_time`` (lockstep only) sees the simulated time after
    every wait; ``emulator_factory`` (virtual only) builds the emulator on the session's
    channel instead of the default one (the twin's plant, friction and gear);
    ``bus_factory`` opens the session's bus instead of ``can.Bus`` (fault injection)."""
    device = device or read_device(request.device_file, request.firmware)
    device = device.at_rate(request.rate_hz)
    if request.reply_timeout_s is not None:
        limits = dataclasses.replace(device.limits, reply_timeout_s=request.reply_timeout_s)
        device = dataclasses.replace(device, limits=limits)
    # Before anything is read or opened: a request past the device file's caps never starts.
    check_hard_caps(device, request.kp, request.kd, real_bus=request.interface != "virtual")
    # The reference is read (and checked) first: bad input leaves nothing behind.
    chosen, start_angle = request_predictor(request)
    paths = SessionPaths(request.out)
    if paths.summary.exists() or paths.telemetry.exists() or paths.can_log.exists():
        raise FileExistsError(f"{paths.folder}: already holds a session")
    budget = None
    if request.thermal_state is not None:  # read (and checked) before anything is written
        thermal = state_path(request.thermal_state, request.channel, device.motor_id)
        motor = f"{request.channel}/{device.motor_id}"
        budget = open_budget(thermal, motor, device.limits, time.time(), request.duration_s)
    paths.folder.mkdir(parents=True, exist_ok=True)
    estop = estop or EStop()
    # Closed in reverse order on any way out: the driver's receive thread, the writers, the
    # bus, the emulator, and last the thermal state (the next session starts from where
    # this one left the winding).
    with contextlib.ExitStack() as resources:
        if budget is not None:
            resources.callback(lambda: close_budget(thermal, motor, budget, time.time()))
        emulator: MotorEmulator | None = None
        if request.interface == "virtual":
            if emulator_factory is None:
                emulator = MotorEmulator.virtual(device, request.channel)
                emulator.set_load_kg(request.load_kg)  # a factory's plant has its own
            else:
                emulator = emulator_factory(device, request.channel)
            # The twin's arm starts where the motion does.
            emulator.plant.reset(device.limits.position.clamp(start_angle))
            if request.timing == "real":
                emulator.start()
            resources.callback(emulator.stop)
            if emulator_setup is not None:
                emulator_setup(emulator)
        # On the virtual bus every sender stamps its own frames (the emulator its replies):
        # in lockstep the traffic log is then in simulated time, as the telemetry.
        extra = {"preserve_timestamps": True} if request.interface == "virtual" else {}
        if bus_factory is not None:
            bus = bus_factory(request)
        else:
            bus = can.Bus(interface=request.interface, channel=request.channel, **extra)
        resources.callback(bus.shutdown)
        traffic = CanTrafficLog(paths.can_log, channel=request.channel)
        resources.callback(traffic.close)
        writer = TelemetryWriter(paths.telemetry, CycleRow)
        resources.callback(writer.close)
        pacer: Pacer = RealTime()
        if request.timing == "lockstep":
            assert emulator is not None
            pacer = Lockstep(emulator, on_time)
        driver = MotorDriver(
            bus,
            device,
            traffic_log=traffic,
            clock=pacer.now,
            threaded=pacer.real_time,
            stamp=pacer.stamp,
            # socketcan stamps a frame in the kernel as it arrives
            frame_timestamps=request.interface == "socketcan",
        )
        resources.callback(driver.close)
        if isinstance(pacer, Lockstep):
            pacer.attach(driver)
        resources.enter_context(estop.handling_signals())
        if isinstance(chosen, ReplayPredictor):
            chosen.start_s = pacer.now()  # the replay plays from the start
        loop = ControlLoop(
            driver,
            device,
            predictor or chosen,
            LoopSettings(
                duration_s=request.duration_s,
                rate_hz=request.rate_hz,
                gains=PDGains(request.kp, request.kd),
                load=load or LoadModel().with_load(request.load_kg),
                unpowered=request.unpowered,
                reference_timing=request.reference,  # type: ignore[arg-type]
            ),
            writer.append,
            monitor=SafetyMonitor(device, estop=estop),
            pacer=pacer,
            budget=budget,
        )
        result = loop.run()
    summary = _summary(result, request, {"listener": dataclasses.asdict(driver.health())})
    atomic_write_json(paths.summary, summary)
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="One assisted session on the AK60-6 (real or emulated); see the module "
        "docstring of exoadapt.control.runner."
    )
    parser.add_argument("--subject", required=True)
    parser.add_argument("--task", required=True)
    parser.add_argument("--out", required=True, type=Path, help="the session's folder")
    reference = parser.add_mutually_exclusive_group()
    reference.add_argument("--model", type=Path, help="a model file (results/train/...)")
    reference.add_argument("--replay", type=Path, help="an elbow table to replay")
    reference.add_argument(
        "--baseline",
        choices=tuple(BASELINES),
        help="a reference without learning (--horizon-steps periods ahead)",
    )
    parser.add_argument("--demo", type=Path, help="the demonstration --model adapts on")
    parser.add_argument(
        "--unpowered",
        action="store_true",
        help="worn but unpowered: record a demonstration (no reference needed)",
    )
    parser.add_argument("--dataset", type=Path, default=Path("results/dataset"))
    parser.add_argument(
        "--horizon-steps",
        type=int,
        default=1,
        help="how far ahead the --model reference reaches, in dataset samples",
    )
    parser.add_argument(
        "--reference",
        choices=REFERENCE_TIMINGS,
        default="lead",
        help="lead: command each forecast when it is made (the paper's); aligned: at the "
        "time it is meant for",
    )
    parser.add_argument("--arm", default="right", choices=ARMS)
    parser.add_argument("--interface", default="virtual", choices=INTERFACES)
    parser.add_argument("--channel", default="exoadapt")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds")
    parser.add_argument("--rate", type=float, default=500.0, help="control rate, Hz")
    parser.add_argument("--kp", type=float, default=20.0, help="N m/rad")
    parser.add_argument("--kd", type=float, default=0.5, help="N m s/rad")
    parser.add_argument("--load", type=float, default=0.0, help="carried load, kg")
    parser.add_argument("--lead", type=float, default=0.0, help="reference lead, s")
    parser.add_argument("--firmware", choices=("v2", "v3"), default=None)
    parser.add_argument("--device", type=Path, default=DEVICE_FILE)
    parser.add_argument(
        "--timing",
        choices=TIMINGS,
        default="real",
        help="lockstep: the emulator's simulated time (virtual only; deterministic)",
    )
    parser.add_argument(
        "--thermal-state",
        type=Path,
        default=None,
        help=f"folder of the motors' thermal states (default on socketcan: {RIG_THERMAL_STATE})",
    )
    parser.add_argument(
        "--reply-timeout",
        type=float,
        default=None,
        help="stale-telemetry limit, s (default: the device file's, scaled to --rate)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    try:
        request = SessionRequest(
            subject=args.subject,
            task=args.task,
            out=args.out,
            replay=args.replay,
            model=args.model,
            baseline=args.baseline,
            demo=args.demo,
            dataset=args.dataset,
            arm=args.arm,
            interface=args.interface,
            channel=args.channel,
            duration_s=args.duration,
            rate_hz=args.rate,
            kp=args.kp,
            kd=args.kd,
            load_kg=args.load,
            lead_s=args.lead,
            firmware=args.firmware,
            device_file=args.device,
            reply_timeout_s=args.reply_timeout,
            timing=args.timing,
            unpowered=args.unpowered,
            horizon_steps=args.horizon_steps,
            reference=args.reference,
            thermal_state=args.thermal_state
            or (RIG_THERMAL_STATE if args.interface == "socketcan" else None),
        )
        summary = run_session(request)
    except (InputError, ValueError) as error:
        log.error("%s", error)
        return EXIT_REFUSED
    log.info(
        "session %s/%s: %s after %d cycles (%.2f s); period p99 %s ms",
        request.subject,
        request.task,
        summary["stop_reason"],
        summary["cycles"],
        summary["stop_time_s"],
        summary["period_p99_ms"],
    )
    if not summary["stopped_cleanly"]:
        log.critical("the stop failed: %s", summary["stop_failure"])
        return EXIT_STOP_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
