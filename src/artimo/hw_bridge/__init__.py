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

from artimo._lazy import lazy_exports

_EXPORTS = {
    "BusConfig": "artimo.hw_bridge.bus",
    "ServoBus": "artimo.hw_bridge.bus",
    "ServoCommError": "artimo.hw_bridge.bus",
    "ServoFault": "artimo.hw_bridge.bus",
    "ServoSettings": "artimo.hw_bridge.bus",
    "ServoState": "artimo.hw_bridge.bus",
    "Calibration": "artimo.hw_bridge.calibration",
    "CalibrationError": "artimo.hw_bridge.calibration",
    "JointCalibration": "artimo.hw_bridge.calibration",
    "example_calibration_path": "artimo.hw_bridge.calibration",
    "load_calibration": "artimo.hw_bridge.calibration",
    "save_calibration": "artimo.hw_bridge.calibration",
    "DynamixelBus": "artimo.hw_bridge.dynamixel_bus",
    "Emulator": "artimo.hw_bridge.emulator",
    "EmulatorConfig": "artimo.hw_bridge.emulator",
    "EmulatorProcess": "artimo.hw_bridge.emulator_process",
    "MockBus": "artimo.hw_bridge.mock_bus",
    "MockConfig": "artimo.hw_bridge.mock_bus",
    "SafetyConfig": "artimo.hw_bridge.safety",
    "SafetyFilter": "artimo.hw_bridge.safety",
    "SafetyStep": "artimo.hw_bridge.safety",
    "servo_settings": "artimo.hw_bridge.safety",
    "bringup_safety": "artimo.hw_bridge.safety",
    "FoundServo": "artimo.hw_bridge.scan",
    "scan_bus": "artimo.hw_bridge.scan",
    "measure_zero_calibration": "artimo.hw_bridge.zero_calibration",
    "ClipSource": "artimo.hw_bridge.sources",
    "LiveSource": "artimo.hw_bridge.sources",
    "TargetSample": "artimo.hw_bridge.sources",
    "TargetSource": "artimo.hw_bridge.sources",
    "ThreadedSource": "artimo.hw_bridge.sources",
    "write_clip": "artimo.hw_bridge.sources",
    "StreamConfig": "artimo.hw_bridge.stream_config",
    "StreamError": "artimo.hw_bridge.stream_config",
    "StreamStats": "artimo.hw_bridge.stream_config",
    "StreamStatus": "artimo.hw_bridge.stream_config",
    "Streamer": "artimo.hw_bridge.streamer",
    "Terminated": "artimo.signals",
    "FAULT_POLICIES": "artimo.hw_bridge.streamer",
    "StateCheck": "artimo.hw_bridge.faults",
    "TrackingMonitor": "artimo.hw_bridge.faults",
    "check_state": "artimo.hw_bridge.faults",
    "TelemetryLog": "artimo.hw_bridge.telemetry",
    "check_latency_timer": "artimo.hw_bridge.latency_timer",
    "read_latency_timer": "artimo.hw_bridge.latency_timer",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
