"""MockBus physics: first-order response against the closed form, speed cap, quantization, stall/overload."""

from __future__ import annotations

import numpy as np
import pytest
from _servo_harness import FakeClock

from artimo.hw_bridge import BusConfig, MockBus, MockConfig, ServoSettings
from artimo.hw_bridge.control_table import CURRENT_UNIT_A, RAD_PER_TICK, VELOCITY_UNIT_RAD_S


def started(physics: MockConfig, profile_velocity: float = 0.0):
    clock = FakeClock()
    bus = MockBus((1, 2), physics, BusConfig(), clock=clock)
    bus.connect()
    bus.configure(
        ServoSettings(np.full(2, -2.0), np.full(2, 2.0), profile_velocity=profile_velocity, watchdog_s=0.0)
    )
    bus.write_goal_positions(np.zeros(2))
    bus.enable_torque()
    return bus, clock


def test_first_order_response_matches_the_closed_form():
    tau = 0.1
    bus, clock = started(MockConfig(time_constant_s=tau, max_speed=100.0))
    bus.write_goal_positions(np.array([0.5, -0.25]))
    goal_ticks = np.round(np.array([0.5, -0.25]) / RAD_PER_TICK) * RAD_PER_TICK
    for t in (0.05, 0.1, 0.3):
        clock.t = 100.0 + t
        expected = goal_ticks * (1 - np.exp(-t / tau))
        np.testing.assert_allclose(bus.read_state().positions, expected, atol=RAD_PER_TICK)


def test_speed_is_capped_by_the_profile_velocity():
    bus, clock = started(MockConfig(time_constant_s=0.01), profile_velocity=1.0)
    bus.write_goal_positions(np.array([1.5, -1.5]))
    clock.advance(0.5)
    state = bus.read_state()
    np.testing.assert_allclose(state.positions, [0.5, -0.5], atol=RAD_PER_TICK)
    np.testing.assert_allclose(state.velocities, [1.0, -1.0], atol=VELOCITY_UNIT_RAD_S)


def test_readings_are_quantized_to_register_units():
    bus, clock = started(MockConfig(time_constant_s=0.07))
    bus.write_goal_positions(np.array([0.3, 0.1]))
    clock.advance(0.033)
    s = bus.read_state()
    for values, unit in (
        (s.positions, RAD_PER_TICK),
        (s.velocities, VELOCITY_UNIT_RAD_S),
        (s.currents, CURRENT_UNIT_A),
    ):
        np.testing.assert_allclose(values / unit, np.round(values / unit), atol=1e-9)


def test_a_load_beyond_the_current_limit_stalls_then_trips_overload():
    physics = MockConfig(overload_after_s=0.5)
    bus, clock = started(physics)
    bus.set_load(2, 1.5 * physics.current_limit_a)
    bus.write_goal_positions(np.array([0.2, 0.2]))
    clock.advance(0.3)
    s = bus.read_state()
    assert s.positions[0] > 0.1 and abs(s.positions[1]) < RAD_PER_TICK  # servo 2 cannot move
    assert s.currents[1] == pytest.approx(physics.current_limit_a, abs=CURRENT_UNIT_A)
    assert not s.hardware_errors.any()
    clock.advance(0.3)
    s = bus.read_state()
    assert s.faults((1, 2)) == {2: ["overload"]} and not bus.servos[2].torque
