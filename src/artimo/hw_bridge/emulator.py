"""A stateful Protocol 2.0 emulator of XM430-W350 servos on a Linux pseudo-terminal.

The unmodified dynamixel-sdk opens ``emulator.port`` like a USB adapter. A thread serves the master
side of the pty: PING, READ, WRITE, SYNC_READ, SYNC_WRITE, FAST_SYNC_READ and REBOOT, CRC checks,
byte stuffing, status error bits (ALERT when Hardware Error Status is set), EEPROM locked under torque
(Access Error), Position Limits, Status Return Level, indirect addresses, the bus watchdog, and
first-order servo motion. With ``wire_time=True`` every packet is delivered when its last byte would
have crossed a UART at ``baud`` (10 bits per byte, plus Return Delay Time before each reply).

Deliberately *not* friendly: the goal register keeps its value across torque off/on (the host must
align goals with present positions before enabling torque), and goals outside the position limits are
refused (Data Limit Error on WRITE, ignored in SYNC_WRITE).
"""

from __future__ import annotations

import logging
import os
import select
import sys
import threading
import time
import tty
from dataclasses import dataclass
from typing import Self

from artimo.errors import ServoError
from artimo.hw_bridge import protocol as p2
from artimo.hw_bridge.control_table import (
    CENTER_TICK,
    EEPROM_END,
    INDIRECT_ADDRESS_1,
    INDIRECT_DATA_1,
    MAX_TICK,
    RAD_PER_TICK,
    REG,
    RETURN_DELAY_UNIT_S,
    TABLE_SIZE,
    WATCHDOG_UNIT_S,
    default_table,
    to_signed,
)
from artimo.hw_bridge.emulated_servo import EmulatedServo
from artimo.hw_bridge.protocol import ErrNum, Inst

__all__ = ["EmulatedServo", "Emulator", "EmulatorConfig"]

log = logging.getLogger(__name__)

_RAM_START = EEPROM_END
_INDIRECT_ADDR_END = INDIRECT_ADDRESS_1 + 56
_INDIRECT_DATA_END = INDIRECT_DATA_1 + 28
_WRITABLE = bytearray(TABLE_SIZE)
for _r in REG.values():
    if _r.writable:
        _WRITABLE[_r.address : _r.address + _r.size] = b"\x01" * _r.size
_WRITABLE[INDIRECT_ADDRESS_1:_INDIRECT_DATA_END] = b"\x01" * (_INDIRECT_DATA_END - INDIRECT_ADDRESS_1)


@dataclass(frozen=True)
class EmulatorConfig:
    """Emulator settings.

    Attributes:
        ids: servo IDs on the bus.
        baud: modelled line rate, bit/s (only used with ``wire_time``).
        wire_time: deliver packets at the pace of a real UART.
        time_constant_s: first-order response of a servo towards its goal, s.
        initial_positions: optional present position per servo, rad (default 0).
        switch_interval_s: while an in-process emulator runs, the interpreter's thread switch interval
            is lowered to this (restored on stop): the SDK's receive loop holds the GIL between reads and
            the default 5 ms would delay every reply. None leaves it alone.
    """

    ids: tuple[int, ...] = tuple(range(1, 21))
    baud: int = 1_000_000
    wire_time: bool = False
    time_constant_s: float = 0.05
    initial_positions: tuple[float, ...] | None = None
    switch_interval_s: float | None = 2e-4


class Emulator:
    """Servos on a pseudo-terminal, served by a thread. Use as a context manager.

    Fault injection (thread-safe): :meth:`set_answering`, :meth:`drop_replies`,
    :meth:`corrupt_replies`, :meth:`inject_hardware_error`; inspection: :meth:`servo`,
    ``instruction_counts``.
    """

    def __init__(self, config: EmulatorConfig = EmulatorConfig()) -> None:
        _check_ids(config.ids)
        self.config = config
        self.servos: dict[int, EmulatedServo] = {}
        for k, sid in enumerate(config.ids):
            servo = EmulatedServo(sid, default_table(sid))
            if config.initial_positions is not None:
                servo.position = CENTER_TICK + config.initial_positions[k] / RAD_PER_TICK
            servo.update(time.monotonic(), config.time_constant_s)
            servo.set("goal_position", CENTER_TICK)
            self.servos[sid] = servo
        self.instruction_counts: dict[int, int] = {}
        self._lock = threading.RLock()
        self._parser = p2.PacketParser()
        self._drop: dict[int, int] = {}
        self._corrupt = 0
        self._bus_free = 0.0
        self._bit_s = p2.BITS_PER_BYTE / float(config.baud)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._saved_switch: float | None = None
        self.port: str = ""

    # --- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> Emulator:
        """Open the pty and start serving; ``self.port`` is the device path to open."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        if self.config.switch_interval_s is not None:
            self._saved_switch = sys.getswitchinterval()
            sys.setswitchinterval(self.config.switch_interval_s)
        self._thread = threading.Thread(target=self._serve, name="dxl-emulator", daemon=True)
        self._thread.start()
        log.debug("emulator on %s with IDs %s", self.port, self.config.ids)
        return self

    def stop(self) -> None:
        """Stop serving and close the pty."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._saved_switch is not None:
            sys.setswitchinterval(self._saved_switch)
            self._saved_switch = None
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- fault injection and inspection --------------------------------------------------------------
    def servo(self, servo_id: int) -> EmulatedServo:
        """The state of servo ``servo_id`` (updated to now)."""
        with self._lock:
            s = self.servos[servo_id]
            s.update(time.monotonic(), self.config.time_constant_s)
            return s

    def set_answering(self, servo_id: int, answering: bool) -> None:
        """A servo that is not answering ignores every packet (a missing or dead servo)."""
        with self._lock:
            self.servos[servo_id].answering = answering

    def drop_replies(self, servo_id: int, count: int) -> None:
        """Swallow the next ``count`` status packets of ``servo_id`` (timeouts)."""
        with self._lock:
            self._drop[servo_id] = count

    def corrupt_replies(self, count: int) -> None:
        """Answer the next ``count`` instructions with a wrong CRC in their first status packet."""
        with self._lock:
            self._corrupt = count

    def inject_hardware_error(self, servo_id: int, bits: int = 1 << 5) -> None:
        """Trip Hardware Error Status (default: overload); torque turns off until REBOOT."""
        with self._lock:
            s = self.servos[servo_id]
            s.update(time.monotonic(), self.config.time_constant_s)
            s.set("hardware_error_status", s.get("hardware_error_status") | bits)
            s.set("torque_enable", 0)

    def set_position(self, servo_id: int, rad: float) -> None:
        """Move a servo by hand (torque off), rad."""
        with self._lock:
            s = self.servos[servo_id]
            s.position = CENTER_TICK + rad / RAD_PER_TICK
            s.update(time.monotonic(), self.config.time_constant_s)

    # --- serving --------------------------------------------------------------------------------------
    def _serve(self) -> None:
        assert self._master is not None
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.02)
            except (OSError, ValueError):
                break
            now = time.monotonic()
            with self._lock:
                self._check_watchdogs(now)
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:  # the host closed its end; wait for it to reopen
                time.sleep(0.005)
                continue
            seen = time.monotonic()
            for pkt in self._parser.feed(data):
                self._handle(pkt, seen)

    def _sleep_until(self, t: float) -> None:
        while True:
            dt = t - time.monotonic()
            if dt <= 0:
                return
            time.sleep(dt)

    def _send(self, servo: EmulatedServo | None, packet: bytes, at: float) -> None:
        if servo is not None:
            with self._lock:
                if self._drop.get(servo.servo_id, 0) > 0:
                    self._drop[servo.servo_id] -= 1
                    return
        if self.config.wire_time:
            start = max(at, self._bus_free)
            end = start + len(packet) * self._bit_s
            self._sleep_until(end)
            self._bus_free = end
        if self._master is not None:
            os.write(self._master, packet)

    def _reply_time(self, servo: EmulatedServo, after: float) -> float:
        return (
            after + servo.get("return_delay_time") * RETURN_DELAY_UNIT_S if self.config.wire_time else after
        )

    def _handle(self, pkt: p2.Packet, seen: float) -> None:
        done = seen
        if self.config.wire_time:  # the instruction's last byte arrives after its wire time
            done = max(seen, self._bus_free) + pkt.raw_length * self._bit_s
            self._sleep_until(done)
            self._bus_free = done
        if pkt.inst == Inst.STATUS:
            return
        self.instruction_counts[pkt.inst] = self.instruction_counts.get(pkt.inst, 0) + 1
        now = time.monotonic()
        with self._lock:
            targets = self._addressed(pkt)
            for s in targets:
                s.last_contact = now
                s.update(now, self.config.time_constant_s)
            replies = self._execute(pkt, targets) if pkt.crc_ok else self._crc_error(pkt)
            if replies and self._corrupt > 0:  # one bad CRC in the reply to this instruction
                self._corrupt -= 1
                servo, packet = replies[0]
                replies[0] = (servo, packet[:-1] + bytes(((packet[-1] + 1) & 0xFF,)))
        t = done
        for servo, packet in replies:
            t = self._reply_time(servo, t) if servo is not None else t
            self._send(servo, packet, t)

    def _addressed(self, pkt: p2.Packet) -> list[EmulatedServo]:
        if pkt.servo_id == p2.BROADCAST_ID:
            if pkt.inst in (Inst.SYNC_READ, Inst.FAST_SYNC_READ):
                ids = list(pkt.params[4:])
            elif pkt.inst == Inst.SYNC_WRITE and len(pkt.params) >= 4:
                n = pkt.params[2] | (pkt.params[3] << 8)
                ids = list(pkt.params[4 :: n + 1])
            else:
                ids = list(self.servos)
        else:
            ids = [pkt.servo_id]
        return [self.servos[i] for i in ids if i in self.servos and self.servos[i].answering]

    def _crc_error(self, pkt: p2.Packet) -> list[tuple[EmulatedServo, bytes]]:
        if pkt.servo_id == p2.BROADCAST_ID or pkt.servo_id not in self.servos:
            return []
        s = self.servos[pkt.servo_id]
        return [(s, p2.status_packet(s.servo_id, ErrNum.CRC | self._alert(s)))] if s.answering else []

    @staticmethod
    def _alert(s: EmulatedServo) -> int:
        return p2.ALERT_BIT if s.get("hardware_error_status") else 0

    def _status(self, s: EmulatedServo, error: int, params: bytes = b"", inst: int = 0):
        level = s.get("status_return_level")
        if level == 0 and inst != Inst.PING or level == 1 and inst not in (Inst.PING, Inst.READ):
            return []
        return [(s, p2.status_packet(s.servo_id, error | self._alert(s), params))]

    def _execute(
        self, pkt: p2.Packet, targets: list[EmulatedServo]
    ) -> list[tuple[EmulatedServo | None, bytes]]:
        inst, prm = pkt.inst, pkt.params
        unicast = pkt.servo_id != p2.BROADCAST_ID
        out: list = []
        if inst == Inst.PING:
            for s in targets:
                info = s.table[0:2] + s.table[6:7]
                out += self._status(s, 0, bytes(info), Inst.PING)
        elif inst == Inst.READ and unicast:
            for s in targets:
                if len(prm) != 4:
                    out += self._status(s, ErrNum.DATA_LENGTH, inst=inst)
                    continue
                addr, n = prm[0] | prm[1] << 8, prm[2] | prm[3] << 8
                if addr + n > TABLE_SIZE:
                    out += self._status(s, ErrNum.DATA_RANGE, inst=inst)
                else:
                    out += self._status(s, 0, s.read(addr, n), inst)
        elif inst == Inst.WRITE:
            for s in targets:
                if len(prm) < 3:
                    err = ErrNum.DATA_LENGTH
                else:
                    err = self._write(s, prm[0] | prm[1] << 8, bytes(prm[2:]))
                if unicast:
                    out += self._status(s, err, inst=inst)
        elif inst == Inst.SYNC_WRITE and len(prm) >= 4:
            addr, n = prm[0] | prm[1] << 8, prm[2] | prm[3] << 8
            body = prm[4:]
            by_id = {body[k]: bytes(body[k + 1 : k + 1 + n]) for k in range(0, len(body) - n, n + 1)}
            for s in targets:
                if s.servo_id in by_id:
                    self._write(s, addr, by_id[s.servo_id])
        elif inst in (Inst.SYNC_READ, Inst.FAST_SYNC_READ) and len(prm) >= 4:
            addr, n = prm[0] | prm[1] << 8, prm[2] | prm[3] << 8
            if inst == Inst.SYNC_READ:
                for s in targets:
                    out += self._status(s, 0, s.read(addr, n), inst)
            else:
                blocks = [(self._alert(s), s.servo_id, s.read(addr, n)) for s in targets]
                if blocks:
                    requested = len(prm) - 4
                    pkt_bytes = p2.fast_sync_read_status(blocks)
                    if len(blocks) < requested:  # a silent servo leaves the packet short
                        length = 1 + requested * (n + 4)
                        pkt_bytes = pkt_bytes[:5] + bytes((length & 0xFF, length >> 8)) + pkt_bytes[7:]
                    out.append((targets[0], pkt_bytes))
        elif inst == Inst.REBOOT and unicast:
            for s in targets:
                out += self._status(s, 0, inst=inst)
                self._reboot(s)
        elif unicast:
            for s in targets:
                out += self._status(s, ErrNum.INSTRUCTION, inst=inst)
        return out

    def _write(self, s: EmulatedServo, addr: int, data: bytes) -> int:
        """Apply a write with the servo's checks; return the error number (0 = done)."""
        n = len(data)
        if addr + n > TABLE_SIZE:
            return ErrNum.DATA_RANGE
        real = [s.resolve(a) for a in range(addr, addr + n)]
        if any(r >= TABLE_SIZE or not _WRITABLE[r] for r in real):
            return ErrNum.ACCESS
        torque = s.get("torque_enable")
        if torque and any(r < EEPROM_END for r in real):
            return ErrNum.ACCESS
        goal = REG["goal_position"].address
        values = dict(zip(real, data))
        if goal in values and goal + 3 in values:
            tick = to_signed(int.from_bytes(bytes(values[goal + k] for k in range(4)), "little"), 4)
            if s.watchdog_tripped:
                return ErrNum.DATA_RANGE
            lo, hi = s.get("min_position_limit"), s.get("max_position_limit")
            if not lo <= tick <= hi:
                return ErrNum.DATA_LIMIT
        te = REG["torque_enable"].address
        if values.get(te) == 1 and s.get("hardware_error_status"):
            return ErrNum.RESULT_FAIL
        for r, v in values.items():
            s.table[r] = v
        wd = REG["bus_watchdog"].address
        if wd in values and values[wd] == 0:
            s.watchdog_tripped = False
        return 0

    def _reboot(self, s: EmulatedServo) -> None:
        fresh = default_table(s.servo_id)
        s.table[_RAM_START:] = fresh[_RAM_START:]  # RAM resets, EEPROM survives
        s.set("goal_position", round(s.position))
        s.watchdog_tripped = False
        s.reboots += 1
        s.update(time.monotonic(), self.config.time_constant_s)

    def _check_watchdogs(self, now: float) -> None:
        for s in self.servos.values():
            wd = s.get("bus_watchdog")
            if wd > 0 and not s.watchdog_tripped and now - s.last_contact > wd * WATCHDOG_UNIT_S:
                s.update(now, self.config.time_constant_s)
                s.watchdog_tripped = True
                s.set("bus_watchdog", -1)
                s.set("goal_position", max(0, min(MAX_TICK, round(s.position))))  # stop where it is
                log.debug("servo %d: bus watchdog expired", s.servo_id)


def _check_ids(ids: tuple[int, ...]) -> None:
    if not ids or len(set(ids)) != len(ids):
        raise ServoError(f"emulator: expected distinct servo IDs, got {ids}")
