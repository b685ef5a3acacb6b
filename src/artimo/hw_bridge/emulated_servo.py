"""One emulated XM430-W350: its control table plus continuous first-order motion (used by the emulator)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from artimo.hw_bridge.control_table import (
    CENTER_TICK,
    INDIRECT_ADDRESS_1,
    INDIRECT_DATA_1,
    NO_LOAD_SPEED_RAD_S,
    RAD_PER_TICK,
    REG,
    TABLE_SIZE,
    VELOCITY_UNIT_RAD_S,
    to_signed,
)

__all__ = ["EmulatedServo"]

_INDIRECT_DATA_END = INDIRECT_DATA_1 + 28


@dataclass
class EmulatedServo:
    """The state of one emulated servo: its control table plus continuous motion state."""

    servo_id: int
    table: bytearray
    position: float = float(CENTER_TICK)  #: ticks, continuous
    velocity: float = 0.0  #: ticks/s
    answering: bool = True
    watchdog_tripped: bool = False
    last_contact: float = field(default_factory=time.monotonic)
    last_update: float = field(default_factory=time.monotonic)
    reboots: int = 0

    def get(self, name: str) -> int:
        """Register value by name (signed where the register is)."""
        reg = REG[name]
        raw = int.from_bytes(self.table[reg.address : reg.address + reg.size], "little")
        return to_signed(raw, reg.size) if reg.signed else raw

    def set(self, name: str, value: int) -> None:
        """Set a register by name (no access checks)."""
        reg = REG[name]
        self.table[reg.address : reg.address + reg.size] = (
            int(value) & ((1 << (8 * reg.size)) - 1)
        ).to_bytes(reg.size, "little")

    def update(self, now: float, tau: float) -> None:
        """Advance the motion to ``now``: first-order towards the goal, speed-limited, when torque is on."""
        dt = max(0.0, now - self.last_update)
        self.last_update = now
        if self.get("torque_enable") and dt > 0:
            err = self.get("goal_position") - self.position
            limit = NO_LOAD_SPEED_RAD_S
            prof = self.get("profile_velocity")
            if prof > 0:
                limit = min(limit, prof * VELOCITY_UNIT_RAD_S)
            vmax = limit / RAD_PER_TICK
            v = max(-vmax, min(vmax, err / tau))
            step = v * dt
            if abs(step) > abs(err):
                step = err
            self.position += step
            self.velocity = step / dt
        else:
            self.velocity = 0.0
        self.set("present_position", round(self.position))
        self.set("present_velocity", round(self.velocity * RAD_PER_TICK / VELOCITY_UNIT_RAD_S))
        current = 0.0
        if self.get("torque_enable"):  # a crude load model: proportional to the position error
            current = max(-1193.0, min(1193.0, 2.0 * (self.get("goal_position") - self.position)))
        self.set("present_current", round(current))
        self.set("moving", int(abs(self.velocity) > 1.0))

    def resolve(self, address: int) -> int:
        """Map an indirect-data address to the address it points at (others unchanged)."""
        if INDIRECT_DATA_1 <= address < _INDIRECT_DATA_END:
            slot = INDIRECT_ADDRESS_1 + 2 * (address - INDIRECT_DATA_1)
            return self.table[slot] | (self.table[slot + 1] << 8)
        return address

    def read(self, address: int, length: int) -> bytes:
        """Bytes ``address .. address+length`` with indirect data resolved."""
        return bytes(
            self.table[self.resolve(a)] if self.resolve(a) < TABLE_SIZE else 0
            for a in range(address, address + length)
        )
