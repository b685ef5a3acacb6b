"""``artimo servo``: stream OP3-layout joint targets to Dynamixel servos, a mock, or the emulator;
``artimo servo scan`` and ``artimo servo calibrate`` for a bring-up.

    artimo servo --calibration cal.json --port /dev/ttyUSB0 --baud 1000000 --source clips/walk
    artimo servo --mock --source clips/walk --duration 5
    artimo servo --emulate --wire-time --source clips/walk --rate 100
    artimo servo scan --port /dev/ttyUSB0                  # IDs, models, firmware, baud rates
    artimo servo calibrate --port /dev/ttyUSB0 --out cal.json   # offsets from the held zero pose

Streaming starts with the conservative bring-up profile (1 rad/s, PWM Limit 40 %, 70 % on the
weight-bearing joints) until ``--full-range``. Torque goes off on exit, Ctrl-C, SIGTERM, SIGHUP and on
any error (or, with ``--on-fault hold``, after holding the pose and lowering the output). Reboots happen
only with ``--reboot ID``. A clip recorded from an OP3 simulation that fell (op3.npz of ``artimo record
--robot op3`` says so) is refused, naming the file and the time of the fall, unless ``--allow-fallen``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from artimo.atomic import atomic_write_json
from artimo.cli.bvh_options import add_up_axis
from artimo.config import config_to_dict
from artimo.errors import ServoError
from artimo.hw_bridge.safety import (
    BRINGUP_PWM_LIMIT,
    BRINGUP_VELOCITY,
    BRINGUP_WEIGHT_PWM_LIMIT,
    SafetyConfig,
    bringup_safety,
)
from artimo.hw_bridge.stream_config import FAULT_POLICIES

__all__ = ["register", "run"]

log = logging.getLogger(__name__)

#: With --emulate, no receive waits less than this (ms): five times the emulator's worst reply on a loaded host.
EMULATOR_MIN_PACKET_TIMEOUT_MS = 1000.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "servo",
        help="stream joint targets to Dynamixel servos (or a mock / emulator)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="calibration JSON (joint -> servo ID, sign, zero offset, limits); required with --port; "
        "default with --mock/--emulate: the packaged OP3 example",
    )
    from artimo.cli.servo_tools import register_verbs

    register_verbs(p.add_subparsers(dest="servo_verb", metavar="{scan,calibrate}",
                                    help="bring-up verbs: find the servos, or calibrate the zero pose "
                                    "(without a verb: stream)"))
    where = p.add_mutually_exclusive_group()
    where.add_argument("--port", help="serial device of the servo bus, e.g. /dev/ttyUSB0")
    where.add_argument("--mock", action="store_true", help="in-memory mock servos")
    where.add_argument(
        "--emulate",
        action="store_true",
        help="Protocol 2.0 emulator on a pseudo-terminal, driven through the real dynamixel-sdk",
    )
    p.add_argument("--baud", type=int, default=1_000_000, help="bit/s (default 1000000; at most 4000000)")
    _add_source_options(p)
    _add_safety_options(p)
    _add_bus_options(p)
    p.set_defaults(func=run)


def _add_source_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--source", default=None, help="(streaming, required) 'live' or a clip folder with op3.npz"
    )
    p.add_argument("--rate", type=float, default=100.0, help="control rate, Hz (default 100)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--loop", action="store_true", help="loop the clip")
    p.add_argument("--allow-fallen", action="store_true",
                   help="stream a clip whose OP3 simulation fell (op3.npz says so; refused by default)")
    p.add_argument(
        "--live-bvh",
        type=Path,
        default=None,
        help="with --source live: play this mocap clip back instead of running the trained controller",
    )
    p.add_argument(
        "--live-checkpoint",
        type=Path,
        default=None,
        help="with --source live: the generator checkpoint or run folder (default: the shipped model)",
    )
    p.add_argument("--live-style", default=None, help="with --source live: the controller's style (default its own)")
    add_up_axis(p, "--live-bvh")
    p.add_argument(
        "--live-stick",
        type=float,
        default=0.0,
        help="with --source live: forward stick in [0, 1] steering the playback (default 0: in place)",
    )


def _add_safety_options(p: argparse.ArgumentParser) -> None:
    safety = SafetyConfig()
    p.add_argument("--max-velocity", type=float, default=None,
                   help=f"joint speed limit of the commands, rad/s (default: the bring-up profile's "
                   f"{BRINGUP_VELOCITY}; with --full-range {safety.max_velocity:.3f}, the XM430's)")
    p.add_argument("--ramp-velocity", type=float, default=0.5, help="speed of the start-up ramp, rad/s")
    p.add_argument("--stale-after", type=float, default=0.1, help="hold the pose when targets are older, s")
    p.add_argument(
        "--torque-off-after", type=float, default=0.5, help="torque off after holding this long, s"
    )
    p.add_argument("--profile-velocity", type=float, default=None,
                   help=f"the servos' own speed cap, rad/s (default: bring-up {BRINGUP_VELOCITY}; with "
                   f"--full-range {safety.profile_velocity:.3f})")
    p.add_argument("--pwm-limit", type=float, default=None,
                   help="the servos' PWM Limit as a fraction of their output (default: bring-up "
                   f"{BRINGUP_PWM_LIMIT}, {BRINGUP_WEIGHT_PWM_LIMIT} on hip/knee/ankle joints; --full-range 1.0)")
    p.add_argument("--full-range", action="store_true",
                   help="leave the bring-up profile: the servos' full speed and output")
    p.add_argument("--on-fault", choices=FAULT_POLICIES, default="torque_off",
                   help="a servo fault: torque off at once (default), or hold the pose on the servos "
                   "that answer, lower their output, then torque off")
    p.add_argument("--telemetry", type=Path, default=None,
                   help="write a per-cycle JSON-lines log (goal, present, current, temperature, voltage, errors)")
    p.add_argument("--watchdog", type=float, default=0.1, help="the servos' bus watchdog, s (0 = off)")


def _add_bus_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--retries", type=int, default=1, help="retries per bus transaction")
    p.add_argument("--max-failures", type=int, default=5, help="consecutive failures before a fault")
    p.add_argument(
        "--rx-timeout-ms", type=float, default=10.0, help="receive timeout beyond the wire time, ms"
    )
    p.add_argument(
        "--min-rx-timeout-ms", type=float, default=None,
        help="no receive (the SDK's pings included) waits less than this, ms (default: 1000 with --emulate, "
             "else 0; an emulator on a busy host, e.g. `artimo servo --port` on an emulator's pseudo-terminal)",
    )
    p.add_argument("--fast-sync-read", action="store_true", help="read with FAST_SYNC_READ")
    p.add_argument(
        "--reboot",
        type=int,
        action="append",
        default=[],
        metavar="ID",
        help="REBOOT this servo before starting (clears a hardware error); repeatable",
    )
    p.add_argument("--wire-time", action="store_true", help="with --emulate: model UART time at --baud")
    p.add_argument("--stats", type=Path, default=None, help="write the run's statistics and config as JSON")
    p.add_argument("--no-progress", action="store_true", help="no live status line")


def _live_source(args: argparse.Namespace):
    """The live OP3 simulation (``artimo.sim.live.loop``) as a threaded target source.

    Pose source: the trained controller (the shipped generator, or ``--live-checkpoint``), as
    ``artimo play --robot op3`` drives it; or, with ``--live-bvh``, a mocap clip played back. Either is
    steered by a constant command (forward stick ``--live-stick``; the controller's style
    ``--live-style``), retargeted onto the OP3 and tracked by MuJoCo physics at the loop's frame rate;
    the streamed targets are the simulated OP3's position-actuator commands (``data.ctrl``, actuator
    order = the servo joint names), which the streamer interpolates to its own rate.
    """
    from artimo.hw_bridge import ThreadedSource

    try:
        import mujoco

        from artimo.control.command import Control
        from artimo.sim.live.loop import ControllerSource, LiveConfig, LiveLoop, PlaybackSource
        from artimo.sim.live.pose_sources import PoseSource
    except ImportError as exc:
        raise ServoError(
            f"--source live needs the live simulation pipeline (artimo.sim.live.loop), which this "
            f"build lacks ({exc}); stream a clip folder recorded by `artimo record --robot op3`"
        ) from exc
    if args.live_bvh is not None:
        from artimo.motion import BVHConfig, detect_profile, read_bvh

        motion = read_bvh(args.live_bvh, BVHConfig(up_axis=args.up_axis))
        pose: PoseSource = PlaybackSource(motion, detect_profile(motion.skeleton))
        what = f"mocap clip {args.live_bvh}"
    else:
        from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller
        from artimo.sim.live.presets import LIVE_CONTROLLER

        checkpoint = args.live_checkpoint
        if checkpoint is None and not default_checkpoint().exists():
            raise ServoError(
                "--source live: no trained model is shipped in this build; pass --live-checkpoint RUN_DIR "
                "(a run of `artimo train`) or --live-bvh TAKE.bvh (a mocap clip played back)"
            )
        controller = load_controller(GenerateConfig(checkpoint=None if checkpoint is None else str(checkpoint),
                                                       controller=LIVE_CONTROLLER))
        pose = ControllerSource(controller)
        what = f"the trained controller ({checkpoint or default_checkpoint()})"
    loop = LiveLoop(pose, LiveConfig(robot="op3"))
    model = loop.model
    names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu))
    styles = {}
    if args.live_style is not None:
        if args.live_style not in pose.styles:
            raise ServoError(f"--live-style {args.live_style!r}: expected one of {list(pose.styles)}")
        styles = {args.live_style: 1.0}
    control = Control(stick=(0.0, float(args.live_stick)), styles=styles)

    def step():
        loop.step(control)
        return names, loop.data.ctrl

    log.info("live OP3 simulation of %s at %.0f fps", what, loop.source.fps)
    return ThreadedSource(step, loop.source.fps, names)


def run(args: argparse.Namespace) -> int:
    if args.servo_verb is not None:
        return args.verb_func(args)
    if not (args.port or args.mock or args.emulate) or args.source is None:
        raise ServoError(
            "artimo servo: streaming needs one of --port DEVICE, --mock, --emulate and --source "
            "(live or a clip folder); or a verb: artimo servo scan | calibrate (see --help)"
        )
    return _stream(args)


def _safety(args: argparse.Namespace, names: tuple[str, ...]) -> SafetyConfig:
    """The safety limits from the options: the bring-up profile for what was not given, unless --full-range."""
    given = {
        k: v
        for k, v in (
            ("max_velocity", args.max_velocity),
            ("profile_velocity", args.profile_velocity),
            ("pwm_limit", args.pwm_limit),
        )
        if v is not None
    }
    base = SafetyConfig(
        ramp_velocity=args.ramp_velocity,
        stale_after_s=args.stale_after,
        torque_off_after_s=args.torque_off_after,
        watchdog_s=args.watchdog,
    )
    if not args.full_range:
        base = bringup_safety(base, names)
    from dataclasses import replace

    return replace(base, **given)


def _stream(args: argparse.Namespace) -> int:
    from artimo.hw_bridge import (
        BusConfig,
        ClipSource,
        StreamConfig,
        Streamer,
        example_calibration_path,
        load_calibration,
    )

    if args.wire_time and not args.emulate:
        raise ServoError("--wire-time only applies to --emulate")
    if args.port and args.calibration is None:
        raise ServoError(
            "--port needs --calibration FILE: the packaged OP3 example's signs and zero offsets are "
            "placeholders, not measured on your robot"
        )
    cal_path = args.calibration or example_calibration_path()
    if args.source == "live":
        calibration = load_calibration(cal_path)
        source = _live_source(args)
        calibration.index_for(source.joint_names)
    else:
        source = ClipSource(args.source, loop=args.loop, allow_fallen=args.allow_fallen)
        calibration = load_calibration(cal_path, required_joints=None)
        calibration.index_for(source.joint_names)  # every calibrated joint must be in the clip
    safety = _safety(args, calibration.names)
    config = StreamConfig(
        rate_hz=args.rate,
        duration_s=args.duration,
        safety=safety,
        reboot_ids=tuple(args.reboot),
        on_fault=args.on_fault,
    )
    if args.port:
        from artimo.hw_bridge import check_latency_timer

        check_latency_timer(args.port, args.rate)
    bus_config = BusConfig(
        retries=args.retries,
        max_consecutive_failures=args.max_failures,
        rx_timeout_margin_ms=args.rx_timeout_ms,
        fast_sync_read=args.fast_sync_read,
        # the emulator shares the host's cores: its replies come late by a scheduler's time slice
        # (up to 208 ms under load, benchmarks/results/emulator_latency.json), never on real hardware
        min_packet_timeout_ms=args.min_rx_timeout_ms if args.min_rx_timeout_ms is not None
        else EMULATOR_MIN_PACKET_TIMEOUT_MS if args.emulate else 0.0,
    )
    bus, where, emulator = _open_bus(args, calibration.ids, bus_config)
    log.info("streaming %s to %d servos (%s) at %.0f Hz", args.source, len(calibration.ids), where, args.rate)

    bar, on_cycle = _progress(args)
    telemetry = None
    if args.telemetry is not None:
        from artimo.hw_bridge import TelemetryLog

        telemetry = TelemetryLog(args.telemetry, calibration.ids)
    streamer = Streamer(bus, calibration, source, config, on_cycle=on_cycle)
    streamer.telemetry = telemetry
    try:
        stats = streamer.run()
    finally:
        if bar is not None:
            bar.close()
        if emulator is not None:
            emulator.stop()
        if args.stats is not None:
            atomic_write_json(
                args.stats,
                {
                    "summary": streamer.stats.summary(),
                    "config": config_to_dict(config),
                    "bus": config_to_dict(bus_config),
                    "calibration": str(cal_path),
                    "source": str(args.source),
                    "target": where,
                },
            )
    print(json.dumps(stats.summary(), indent=2))
    return 0


def _open_bus(args: argparse.Namespace, ids: tuple[int, ...], bus_config):
    """The bus the options name (mock, emulator in its own process, or the port), where it is, and the
    emulator process to stop afterwards (None without --emulate)."""
    from artimo.hw_bridge import DynamixelBus, EmulatorConfig, EmulatorProcess, MockBus

    if args.mock:
        return MockBus(ids, config=bus_config), "mock bus", None
    if args.emulate:
        emulator = EmulatorProcess(EmulatorConfig(ids=ids, baud=args.baud, wire_time=args.wire_time))
        emulator.start()  # its own process: an emulator thread would fight the SDK's busy-wait for the GIL
        return DynamixelBus(emulator.port, ids, args.baud, bus_config), f"emulator on {emulator.port}", emulator
    return DynamixelBus(args.port, ids, args.baud, bus_config), args.port, None


def _progress(args: argparse.Namespace):
    """The status bar (None with --no-progress) and the streamer's per-cycle callback that feeds it."""
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        total = int(args.duration * args.rate) if args.duration else None
        bar = tqdm(total=total, unit="cycle", desc="servo", file=sys.stderr, mininterval=0.25)
    last = [0.0]

    def on_cycle(status) -> None:
        if bar is None:
            return
        bar.update(1)
        now = time.monotonic()
        if now - last[0] > 0.25:
            last[0] = now
            phase = "ramp" if status.ramping else ("HOLD" if status.held else "run")
            bar.set_postfix_str(
                f"{phase} work {status.cycle_ms:.2f} ms overruns {status.overruns} "
                f"comm err {status.comm_errors} clamps {status.limit_clamps}/{status.step_clamps}",
                refresh=False,
            )

    return bar, on_cycle
