"""The XM430-W350 control table (Protocol 2.0): addresses, sizes, defaults, units and conversions.

Robot-independent servo constants live here and only here; the bus implementations, the mock and the
emulator all read them. Figures from the ROBOTIS e-Manual (XM430-W350, model number 1020):
4096 ticks per revolution with 0 rad at tick 2048, velocity unit 0.229 rpm, current unit 2.69 mA,
EEPROM area 0..63 (writable only with torque off), RAM area from 64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BAUD_CODES",
    "CENTER_TICK",
    "CURRENT_UNIT_A",
    "EEPROM_END",
    "HW_ERROR_BITS",
    "INDIRECT_ADDRESS_1",
    "INDIRECT_DATA_1",
    "MAX_TICK",
    "MODEL_NUMBER_XM430_W350",
    "NO_LOAD_SPEED_RAD_S",
    "OPERATING_MODE_POSITION",
    "PROFILE_VELOCITY_UNIT_RAD_S",
    "RAD_PER_TICK",
    "REG",
    "RETURN_DELAY_UNIT_S",
    "STALL_TORQUE_NM",
    "TABLE_SIZE",
    "TICKS_PER_REV",
    "VELOCITY_UNIT_RAD_S",
    "WATCHDOG_UNIT_S",
    "Register",
    "current_to_amp",
    "decode_hardware_error",
    "default_table",
    "rad_to_ticks",
    "ticks_to_rad",
    "to_signed",
    "velocity_to_rad_s",
]


@dataclass(frozen=True)
class Register:
    """One control-table item: ``address`` (byte offset), ``size`` (1, 2 or 4 bytes), writability."""

    name: str
    address: int
    size: int
    writable: bool = True
    default: int = 0
    signed: bool = False


_REGISTERS = (
    Register("model_number", 0, 2, False, 1020),
    Register("model_information", 2, 4, False, 0),
    Register("firmware_version", 6, 1, False, 48),
    Register("id", 7, 1, True, 1),
    Register("baud_rate", 8, 1, True, 1),
    Register("return_delay_time", 9, 1, True, 250),
    Register("drive_mode", 10, 1, True, 0),
    Register("operating_mode", 11, 1, True, 3),
    Register("secondary_id", 12, 1, True, 255),
    Register("protocol_type", 13, 1, True, 2),
    Register("homing_offset", 20, 4, True, 0, signed=True),
    Register("moving_threshold", 24, 4, True, 10),
    Register("temperature_limit", 31, 1, True, 80),
    Register("max_voltage_limit", 32, 2, True, 160),
    Register("min_voltage_limit", 34, 2, True, 95),
    Register("pwm_limit", 36, 2, True, 885),
    Register("current_limit", 38, 2, True, 1193),
    Register("velocity_limit", 44, 4, True, 200),
    Register("max_position_limit", 48, 4, True, 4095),
    Register("min_position_limit", 52, 4, True, 0),
    Register("shutdown", 63, 1, True, 0x34),
    Register("torque_enable", 64, 1, True, 0),
    Register("led", 65, 1, True, 0),
    Register("status_return_level", 68, 1, True, 2),
    Register("registered_instruction", 69, 1, False, 0),
    Register("hardware_error_status", 70, 1, False, 0),
    Register("velocity_i_gain", 76, 2, True, 1920),
    Register("velocity_p_gain", 78, 2, True, 100),
    Register("position_d_gain", 80, 2, True, 0),
    Register("position_i_gain", 82, 2, True, 0),
    Register("position_p_gain", 84, 2, True, 800),
    Register("bus_watchdog", 98, 1, True, 0, signed=True),
    Register("goal_pwm", 100, 2, True, 885, signed=True),
    Register("goal_current", 102, 2, True, 1193, signed=True),
    Register("goal_velocity", 104, 4, True, 0, signed=True),
    Register("profile_acceleration", 108, 4, True, 0),
    Register("profile_velocity", 112, 4, True, 0),
    Register("goal_position", 116, 4, True, 2048, signed=True),
    Register("realtime_tick", 120, 2, False, 0),
    Register("moving", 122, 1, False, 0),
    Register("moving_status", 123, 1, False, 0),
    Register("present_pwm", 124, 2, False, 0, signed=True),
    Register("present_current", 126, 2, False, 0, signed=True),
    Register("present_velocity", 128, 4, False, 0, signed=True),
    Register("present_position", 132, 4, False, 2048, signed=True),
    Register("velocity_trajectory", 136, 4, False, 0, signed=True),
    Register("position_trajectory", 140, 4, False, 0, signed=True),
    Register("present_input_voltage", 144, 2, False, 120),
    Register("present_temperature", 146, 1, False, 30),
)

#: Registers by name, e.g. ``REG["goal_position"].address == 116``.
REG: dict[str, Register] = {r.name: r for r in _REGISTERS}

MODEL_NUMBER_XM430_W350 = 1020
EEPROM_END = 64  #: addresses below this are EEPROM: writable only with torque off (else Access Error)
TABLE_SIZE = 256  #: bytes of the emulated table (covers indirect address/data 1..28)
INDIRECT_ADDRESS_1 = 168  #: Indirect Address 1..28 at 168 + 2 (n - 1), 2 bytes each
INDIRECT_DATA_1 = 224  #: Indirect Data 1..28 at 224 + (n - 1), 1 byte each
OPERATING_MODE_POSITION = 3

TICKS_PER_REV = 4096
CENTER_TICK = 2048  #: 0 rad
MAX_TICK = 4095
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0  #: Present Velocity unit, 0.229 rpm
PROFILE_VELOCITY_UNIT_RAD_S = VELOCITY_UNIT_RAD_S  #: Profile Velocity unit (velocity-based profile)
CURRENT_UNIT_A = 2.69e-3  #: Present Current unit, 2.69 mA
WATCHDOG_UNIT_S = 0.020  #: Bus Watchdog unit, 20 ms
RETURN_DELAY_UNIT_S = 2e-6  #: Return Delay Time unit, 2 us
NO_LOAD_SPEED_RAD_S = 46.0 * 2.0 * math.pi / 60.0  #: about 4.8 rad/s at 12 V
STALL_TORQUE_NM = 4.1  #: at 12 V

#: Baud Rate register (8) value -> bits per second.
BAUD_CODES: dict[int, int] = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}

#: Hardware Error Status (70) bit -> meaning.
HW_ERROR_BITS: dict[int, str] = {
    0: "input voltage",
    2: "overheating",
    3: "motor encoder",
    4: "electrical shock",
    5: "overload",
}


def rad_to_ticks(rad: np.ndarray | float) -> np.ndarray:
    """Servo shaft angle (rad, 0 = centre) to the nearest Goal Position tick (int64, unclipped)."""
    return np.rint(np.asarray(rad, dtype=np.float64) / RAD_PER_TICK).astype(np.int64) + CENTER_TICK


def ticks_to_rad(ticks: np.ndarray | int) -> np.ndarray:
    """Present/Goal Position ticks to the shaft angle in rad (tick 2048 = 0 rad)."""
    return (np.asarray(ticks, dtype=np.float64) - CENTER_TICK) * RAD_PER_TICK


def velocity_to_rad_s(raw: np.ndarray | int) -> np.ndarray:
    """Present Velocity (signed, 0.229 rpm units) to rad/s."""
    return np.asarray(raw, dtype=np.float64) * VELOCITY_UNIT_RAD_S


def current_to_amp(raw: np.ndarray | int) -> np.ndarray:
    """Present Current (signed, 2.69 mA units) to amperes."""
    return np.asarray(raw, dtype=np.float64) * CURRENT_UNIT_A


def to_signed(value: int, size: int) -> int:
    """Interpret the unsigned little-endian ``size``-byte integer ``value`` as two's complement."""
    bits = 8 * size
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def decode_hardware_error(status: int) -> list[str]:
    """Names of the bits set in Hardware Error Status (70), e.g. ``["overload"]``."""
    return [name for bit, name in HW_ERROR_BITS.items() if status & (1 << bit)]


def default_table(servo_id: int) -> bytearray:
    """The factory control table of one XM430-W350 with ID ``servo_id`` (``TABLE_SIZE`` bytes)."""
    table = bytearray(TABLE_SIZE)
    for reg in _REGISTERS:
        value = reg.default & ((1 << (8 * reg.size)) - 1)
        table[reg.address : reg.address + reg.size] = value.to_bytes(reg.size, "little")
    table[REG["id"].address] = servo_id
    for n in range(28):  # indirect address n+1 points at indirect data n+1 by default
        addr = INDIRECT_ADDRESS_1 + 2 * n
        table[addr : addr + 2] = (INDIRECT_DATA_1 + n).to_bytes(2, "little")
    return table
