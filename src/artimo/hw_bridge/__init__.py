"""artimo.hw_bridge: streaming joint targets to Dynamixel servos, behind a mock and an emulator.

``ServoBus`` (abstract) with ``DynamixelBus`` (dynamixel-sdk, imported lazily), ``MockBus`` and a
Protocol 2.0 ``Emulator`` on a pseudo-terminal; ``Calibration`` files; the ``SafetyFilter``; the
fixed-rate ``Streamer`` with clip and live ``TargetSource``s.

Example (the emulator stands in for a USB adapter; use ``DynamixelBus("/dev/ttyUSB0", ...)`` on hardware)::

    from artimo.hw_bridge import (ClipSource, DynamixelBus, Emulator, EmulatorConfig, StreamConfig,
                                  Streamer, load_calibration)

    cal = load_calibration("op3_calibration.json")
    with Emulator(EmulatorConfig(ids=cal.ids)) as emu:
        bus = DynamixelBus(emu.port, cal.ids, baud=1_000_000)
        stats = Streamer(bus, cal, ClipSource("clips/walk"), StreamConfig(rate_hz=100.0)).run()
"""

from artimo.hw_bridge.bus import BusConfig, ServoBus, ServoCommError, ServoFault, ServoSettings, ServoState
from artimo.hw_bridge.calibration import (
    Calibration,
    CalibrationError,
    JointCalibration,
    example_calibration_path,
    load_calibration,
    save_calibration,
)
from artimo.hw_bridge.dynamixel_bus import DynamixelBus
from artimo.hw_bridge.emulator import Emulator, EmulatorConfig
from artimo.hw_bridge.emulator_process import EmulatorProcess
from artimo.hw_bridge.mock_bus import MockBus, MockConfig
from artimo.hw_bridge.safety import SafetyConfig, SafetyFilter, SafetyStep, servo_settings
from artimo.hw_bridge.sources import (
    ClipSource,
    LiveSource,
    TargetSample,
    TargetSource,
    ThreadedSource,
    write_clip,
)
from artimo.hw_bridge.streamer import (
    StreamConfig,
    Streamer,
    StreamError,
    StreamStats,
    StreamStatus,
    Terminated,
)

__all__ = [
    "BusConfig",
    "Calibration",
    "CalibrationError",
    "ClipSource",
    "DynamixelBus",
    "Emulator",
    "EmulatorConfig",
    "EmulatorProcess",
    "JointCalibration",
    "LiveSource",
    "MockBus",
    "MockConfig",
    "SafetyConfig",
    "SafetyFilter",
    "SafetyStep",
    "ServoBus",
    "ServoCommError",
    "ServoFault",
    "ServoSettings",
    "ServoState",
    "StreamConfig",
    "StreamError",
    "StreamStats",
    "StreamStatus",
    "Streamer",
    "TargetSample",
    "TargetSource",
    "Terminated",
    "ThreadedSource",
    "example_calibration_path",
    "load_calibration",
    "save_calibration",
    "servo_settings",
    "write_clip",
]
