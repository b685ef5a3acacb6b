"""The streamer: joint targets from a source, through the safety filter, to a servo bus at a fixed rate.

Start-up: connect, (explicit reboots), torque off, write the servo-side safety layer, read the present
positions, align the goals with them, torque on, then ramp to the first target. Each cycle (on a
monotonic clock; on overrun the schedule re-phases instead of bursting to catch up): read state and
hardware errors, sample the source, filter, sync-write goals, account. Torque goes off (and the bus
watchdog is cleared) on every exit: the end of the source or ``duration_s``, Ctrl-C, SIGTERM, SIGHUP
(a closed terminal or SSH session), any exception; the shutdown path logs its own failures and never
raises.

Start-up checks, before torque on: the bus can carry ``rate_hz`` at its baud rate (the wire-time
model, :meth:`ServoBus.cycle_wire_s`) and the watchdog outlasts a period; the goals written equal to the
present positions are read back (a lost packet would make a servo jump to its old goal). Every cycle
the read is checked by :func:`artimo.hw_bridge.faults.check_state` (expired watchdog, reboot/brownout,
hardware error in the Shutdown mask, torque lost) and by a :class:`TrackingMonitor`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np

from artimo.errors import ServoError
from artimo.hw_bridge.bus import ServoBus, ServoCommError, ServoFault
from artimo.hw_bridge.calibration import Calibration
from artimo.hw_bridge.faults import TrackingMonitor, check_state
from artimo.hw_bridge.safety import SafetyFilter, servo_settings
from artimo.hw_bridge.sources import TargetSource
from artimo.hw_bridge.startup_checks import align_goals, check_rate
from artimo.hw_bridge.stream_config import StreamConfig, StreamError, StreamStats, StreamStatus
from artimo.hw_bridge.telemetry import TelemetryLog
from artimo.signals import signals_blocked, terminating_signals_raise

__all__ = ["Streamer"]

log = logging.getLogger(__name__)


class Streamer:
    """Streams ``source`` through the safety filter to ``bus`` for the joints of ``calibration``.

    Args:
        bus: a not yet connected :class:`ServoBus` whose ``ids`` equal ``calibration.ids``.
        calibration: joint names, servo mapping and limits.
        source: the targets.
        config: rate, duration, safety.
        clock: monotonic clock, s.
        sleep: sleep function, s (injectable for tests).
        on_cycle: called with a :class:`StreamStatus` after every cycle (CLI status line).
        telemetry: a per-cycle log (:class:`artimo.hw_bridge.telemetry.TelemetryLog`), closed on exit.
    """

    def __init__(
        self,
        bus: ServoBus,
        calibration: Calibration,
        source: TargetSource,
        config: StreamConfig = StreamConfig(),
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        on_cycle: Callable[[StreamStatus], None] | None = None,
        telemetry: TelemetryLog | None = None,
    ) -> None:
        if tuple(bus.ids) != calibration.ids:
            raise ServoError(f"bus IDs {bus.ids} differ from the calibration's {calibration.ids}")
        if not config.rate_hz > 0:
            raise ServoError(f"rate_hz: expected a positive rate, got {config.rate_hz}")
        self.bus, self.calibration, self.source, self.config = bus, calibration, source, config
        self.clock, self.sleep, self.on_cycle = clock, sleep, on_cycle
        self.telemetry = telemetry
        self.safety = SafetyFilter(calibration, config.safety, config.rate_hz)
        self.stats = StreamStats(calibration.names)
        self._index: tuple[tuple[str, ...], np.ndarray] | None = None
        self._connected = False
        self._torque_on = False
        self._warned: set[int] = set()
        self._ramp_target: np.ndarray | None = None
        self._last_goal: np.ndarray | None = None  # servo rad (N,): the last goal sent
        self._last_present: np.ndarray | None = None  # servo rad (N,): the last good read
        self._tracking = TrackingMonitor(
            len(calibration.ids), config.safety.max_tracking_error, config.safety.tracking_error_cycles
        )

    def run(self) -> StreamStats:
        """Run until the source ends, ``duration_s`` passes, a signal, or an error; torque off always."""
        with terminating_signals_raise():
            try:
                self._startup()
                self._loop()
            except BaseException as exc:
                self.stats.stop_reason = f"{type(exc).__name__}: {exc}"
                if self._connected:  # a fault while connecting is the caller's to report, once
                    log.error("stopping: %s", self.stats.stop_reason)
                if isinstance(exc, ServoFault) and self.config.on_fault == "hold" and self._torque_on:
                    self._hold_after_fault(exc)
                raise
            finally:
                self._shutdown()
        log.info("stream done: %s", self.stats.summary())
        return self.stats

    # --- phases ---------------------------------------------------------------------------------------
    def _startup(self) -> None:
        bus, cal = self.bus, self.calibration
        check_rate(self.bus, self.calibration, self.config)  # before touching the bus
        bus.connect()
        self._connected = True
        for sid in self.config.reboot_ids:
            log.warning("rebooting servo %d on request", sid)
            bus.reboot(sid)
        if self.config.torque_off_at_start:
            bus.disable_torque()
        bus.configure(servo_settings(cal, self.config.safety))
        state = bus.read_state()
        self._check_faults(state)
        first = self.safety.start(cal.servo_to_joint(state.positions))
        align_goals(bus, cal.joint_to_servo(first))  # goals = present before torque on, confirmed
        bus.enable_torque()
        self._torque_on = True
        log.info(
            "torque on for %d servos; ramping to the first target at %.2f rad/s",
            len(cal.ids),
            self.config.safety.ramp_velocity,
        )

    def _loop(self) -> None:
        cfg, bus, cal, stats = self.config, self.bus, self.calibration, self.stats
        period = 1.0 / cfg.rate_hz
        start = self.clock()
        phase, ticks = start, 0
        play_t0: float | None = None
        last_log = start
        last_cycle = None
        last_goal: np.ndarray | None = None
        while True:
            now = self.clock()
            if cfg.duration_s is not None and now - start >= cfg.duration_s - 1e-9:
                stats.stop_reason = "duration reached"
                break
            if last_cycle is not None:
                self._check_gap(now - last_cycle)
            last_cycle = now
            state = self._read_checked(last_goal)
            t_play = 0.0 if play_t0 is None else now - play_t0
            sample = self.source.sample(t_play, now)
            if sample is None:
                stats.stop_reason = "source finished"
                break
            target = self._target_of(sample)
            present = None if state is None else cal.servo_to_joint(state.positions)
            step = self.safety.step(target, sample.time, now, present)
            if step.torque_off:
                raise StreamError(
                    f"no valid target for {cfg.safety.torque_off_after_s} s ({step.reason}): torque off"
                )
            if play_t0 is None and not self.safety.ramping:
                play_t0 = now
            goal = last_goal = self._last_goal = cal.joint_to_servo(step.command)
            try:
                bus.write_goal_positions(goal)
            except ServoCommError as exc:
                stats.comm_errors += 1
                log.debug("cycle %d: %s", stats.cycles, exc)
            if state is not None:
                stats.max_tracking_error = max(
                    stats.max_tracking_error, float(np.max(np.abs(state.positions - goal)))
                )
            self._account(step, now, start)
            if self.telemetry is not None:
                self.telemetry.record(now - start, stats.cycles, goal, state, step.held)
            if now - last_log >= cfg.log_every_s:
                last_log = now
                self._log_progress(now - start)
            ticks += 1
            t_next = phase + ticks * period  # from an index, so that no rounding error accumulates
            after = self.clock()
            if after > t_next:  # overrun: re-phase rather than burst to catch up
                stats.overruns += 1
                phase, ticks = after, 0
            else:
                self.sleep(t_next - after)
        stats.elapsed_s = self.clock() - start

    def _check_gap(self, gap: float) -> None:
        """Account a cycle's period ``gap`` (s); a stall longer than the servos' watchdog stops the stream."""
        self.stats.period_ms.append(1e3 * gap)
        watchdog = self.config.safety.watchdog_s
        if 0 < watchdog < gap:
            raise StreamError(
                f"the host stalled {gap:.3f} s, longer than the servos' bus watchdog "
                f"({watchdog} s): they stopped and refuse goals; torque off"
            )

    def _read_checked(self, last_goal: np.ndarray | None):
        """This cycle's read, checked for faults and tracking; None when it failed (transient: hold; a fault
        comes from the bus after N in a row)."""
        try:
            state = self.bus.read_state()
        except ServoCommError as exc:
            self.stats.comm_errors += 1
            log.debug("cycle %d: %s", self.stats.cycles, exc)
            return None
        self._last_present = state.positions
        self._check_faults(state)
        if last_goal is not None:
            self._check_tracking(state.positions, last_goal)
        return state

    def _target_of(self, sample) -> np.ndarray | None:
        """The sample's joint targets in calibration order, or the latched first target while ramping."""
        target = None if sample.targets is None else np.asarray(sample.targets)[self._indices(sample.names)]
        if self.safety.ramping and target is not None and np.all(np.isfinite(target)):
            # ramp to the first valid target, latched: a live target moving faster than the ramp
            # would otherwise never be reached (a clip's time is frozen meanwhile anyway)
            if self._ramp_target is None:
                self._ramp_target = target.copy()
            target = self._ramp_target
        return target

    def _log_progress(self, elapsed: float) -> None:
        stats = self.stats
        log.info(
            "%d cycles, %.1f Hz, work p50 %.2f ms, overruns %d, comm errors %d, clamps %d/%d",
            stats.cycles,
            stats.cycles / max(elapsed, 1e-9),
            float(np.median(stats.cycle_ms)),
            stats.overruns,
            stats.comm_errors,
            int(stats.limit_clamps.sum()),
            int(stats.step_clamps.sum()),
        )

    def _account(self, step, now: float, start: float) -> None:
        stats = self.stats
        stats.cycles += 1
        stats.elapsed_s = now - start
        stats.cycle_ms.append(1e3 * (self.clock() - now))
        stats.held_cycles += int(step.held)
        if step.ramping:
            stats.ramp_cycles += 1
        else:
            new = step.limit_clamped & (stats.limit_clamps == 0)
            for k in np.flatnonzero(new):
                log.warning("joint %s: target clamped to its limits", self.calibration.names[k])
            stats.limit_clamps += step.limit_clamped
            stats.step_clamps += step.step_clamped
        if self.on_cycle is not None:
            self.on_cycle(
                StreamStatus(
                    stats.cycles,
                    stats.elapsed_s,
                    stats.cycle_ms[-1],
                    stats.overruns,
                    stats.comm_errors,
                    step.held,
                    step.ramping,
                    int(stats.limit_clamps.sum()),
                    int(stats.step_clamps.sum()),
                )
            )

    def _shutdown(self) -> None:
        """Torque off, watchdog cleared, port closed, source closed: each tried, none raises."""
        with signals_blocked():
            if self._connected:
                for what, action in (
                    ("torque off", self.bus.disable_torque),
                    ("watchdog clear", self.bus.clear_watchdog),
                    ("port close", self.bus.close),
                ):
                    try:
                        action()
                        log.info("%s", what)
                    except ServoError as exc:
                        log.error("%s failed: %s", what, exc)
                self._torque_on = False
            try:
                if self.telemetry is not None:
                    self.telemetry.close()
                self.source.close()
            except Exception as exc:  # noqa: BLE001 - a source's own failure must not hide the stream's
                log.error("closing the telemetry log or the source failed: %s", exc)

    def _hold_after_fault(self, fault: ServoFault) -> None:
        """``on_fault="hold"``: the last safe pose, then Goal PWM down to 0 (see :class:`StreamConfig`)."""
        cfg, bus = self.config, self.bus
        if self._last_goal is None:
            return
        goal = self._last_goal.copy()
        if fault.servo_id in bus.ids and self._last_present is not None:
            k = bus.ids.index(fault.servo_id)
            goal[k] = self._last_present[k]  # do not fight the servo that failed
        log.warning(
            "fault: holding the last pose %.2f s, then the output down over %.2f s",
            cfg.fault_hold_s,
            cfg.fault_ramp_s,
        )
        period = 1.0 / cfg.rate_hz
        t0 = self.clock()
        with signals_blocked():
            while True:
                elapsed = self.clock() - t0
                if elapsed > cfg.fault_hold_s + cfg.fault_ramp_s + 1e-9:
                    return
                ramp = (elapsed - cfg.fault_hold_s) / cfg.fault_ramp_s if cfg.fault_ramp_s > 0 else 1.0
                try:
                    bus.write_pwm_fraction(float(np.clip(1.0 - ramp, 0.0, 1.0)))
                    bus.write_goal_positions(goal)  # also feeds the answering servos' watchdog
                except ServoError as exc:
                    log.error("holding after the fault failed: %s", exc)
                    return
                self.sleep(period)

    # --- helpers ------------------------------------------------------------------------------------
    def _indices(self, names: tuple[str, ...]) -> np.ndarray:
        if self._index is None or self._index[0] != names:
            self._index = (names, self.calibration.index_for(names))
        return self._index[1]

    def _check_faults(self, state) -> None:
        check = check_state(state, self.bus.ids, self.bus.shutdown_masks, self._torque_on)
        for sid, why in check.warnings.items():
            if sid not in self._warned:
                self._warned.add(sid)
                log.warning("servo %d: %s", sid, why)
        if check.faults:
            sid, why = next(iter(check.faults.items()))
            others = {k: v for k, v in check.faults.items() if k != sid}
            raise ServoFault(why + (f"; also {others}" if others else ""), servo_id=sid)

    def _check_tracking(self, positions: np.ndarray, goal: np.ndarray) -> None:
        k = self._tracking.update(positions, goal)
        if k is not None:
            j = self.calibration.joints[k]
            raise ServoFault(
                f"tracking error {abs(positions[k] - goal[k]):.3f} rad above "
                f"{self._tracking.threshold} rad for {self._tracking.cycles} cycles in a row: the servo "
                "cannot follow (blocked, overloaded, a loose horn or a wrong calibration)",
                servo_id=j.id,
                joint=j.name,
            )
