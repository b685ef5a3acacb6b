"""One contract, two buses: every test runs against MockBus and against DynamixelBus on the emulator."""

from __future__ import annotations

import numpy as np
import pytest
from _servo_harness import IDS

from artimo.errors import ServoError
from artimo.hw_bridge import ServoCommError, ServoFault, ServoSettings
from artimo.hw_bridge.control_table import RAD_PER_TICK, rad_to_ticks

N = len(IDS)
TICK = RAD_PER_TICK


def settings(lo=-1.0, hi=1.0, **kw) -> ServoSettings:
    return ServoSettings(np.full(N, lo), np.full(N, hi), **kw)


def start(h, **kw):
    """Connect, configure, align goals with present positions, torque on.

    The bus watchdog defaults to 2 s here (the longest the servo allows is 2.54 s): tests that are
    not about the watchdog must not trip it when a loaded machine pauses the test for 100 ms.
    """
    kw.setdefault("watchdog_s", 2.0)
    h.bus.connect()
    h.bus.configure(settings(**kw))
    h.bus.write_goal_positions(h.bus.read_state().positions)
    h.bus.enable_torque()


def test_reads_have_one_value_per_servo_and_report_initial_positions(harness_factory):
    init = (0.3, -0.2, 0.1, 0.0)
    h = harness_factory(initial=init)
    h.bus.connect()
    state = h.bus.read_state()
    for arr in (state.positions, state.velocities, state.currents, state.hardware_errors):
        assert arr.shape == (N,)
    np.testing.assert_allclose(state.positions, init, atol=TICK)
    assert not state.hardware_errors.any()


def test_missing_servo_fails_connect_naming_it(harness):
    harness.unplug(3)
    with pytest.raises(ServoFault, match="3") as err:
        harness.bus.connect()
    assert err.value.servo_id == 3


def test_configure_writes_position_limits_into_the_servos(harness):
    harness.bus.connect()
    harness.bus.configure(settings(-0.5, 0.75))
    lo, hi = (int(v) for v in rad_to_ticks(np.array([-0.5, 0.75])))
    for sid in IDS:
        assert harness.limits(sid) == (lo, hi)


def test_configure_is_refused_with_torque_on(harness):
    start(harness)
    with pytest.raises(ServoError, match="torque"):
        harness.bus.configure(settings())


def test_goal_positions_are_reached(harness):
    start(harness)
    goal = np.array([0.5, -0.4, 0.2, 0.0])
    for _ in range(30):
        harness.bus.write_goal_positions(goal)
        harness.wait(0.01)
    state = harness.bus.read_state()
    np.testing.assert_allclose(state.positions, goal, atol=3 * TICK)
    assert np.all(np.isfinite(state.velocities)) and np.all(np.isfinite(state.currents))


def test_servo_refuses_goals_outside_its_own_limits(harness):
    start(harness, lo=-0.5, hi=0.5)
    for _ in range(20):
        harness.bus.write_goal_positions(np.full(N, 1.0))  # beyond the servo's Max Position Limit
        harness.wait(0.01)
    assert np.all(harness.bus.read_state().positions <= 0.5 + TICK)


def test_profile_velocity_caps_the_servo_speed(harness):
    start(harness, profile_velocity=1.0)
    t0 = harness.now()
    for _ in range(20):
        harness.bus.write_goal_positions(np.full(N, 0.9))
        harness.wait(0.01)
    moved = harness.bus.read_state().positions
    elapsed = harness.now() - t0
    assert np.all(moved > 0.02)  # it moves ...
    assert np.all(moved <= 1.0 * elapsed + 3 * TICK)  # ... but no faster than 1 rad/s


def test_timeouts_are_retried_then_become_a_fault_naming_the_servo(harness):
    start(harness)
    harness.drop(2, 1)
    assert harness.bus.read_state().positions.shape == (N,)  # one retry absorbs one lost reply
    harness.drop(2, 1000)
    for _ in range(2):
        with pytest.raises(ServoCommError) as err:
            harness.bus.read_state()
        assert not isinstance(err.value, ServoFault) and err.value.servo_id == 2
    with pytest.raises(ServoFault, match="consecutive") as err:
        harness.bus.read_state()
    assert err.value.servo_id == 2
    harness.drop(2, 0)
    harness.bus.read_state()  # the bus recovers once the servo answers again
    assert harness.bus.failures.consecutive == 0


def test_corrupt_replies_are_never_used_as_data(harness_factory):
    h = harness_factory(initial=(0.3, 0.3, 0.3, 0.3))
    h.bus.connect()
    h.corrupt(1)
    np.testing.assert_allclose(h.bus.read_state().positions, 0.3, atol=TICK)  # retried, not zeros
    h.corrupt(2)
    with pytest.raises(ServoCommError):
        h.bus.read_state()


def test_hardware_error_is_read_every_cycle_and_needs_an_explicit_reboot(harness):
    start(harness)
    harness.overload(2)
    state = harness.bus.read_state()
    assert state.hardware_errors[1] & (1 << 5)
    assert state.faults(IDS) == {2: ["overload"]}
    assert not harness.torque(2)
    with pytest.raises(ServoError) as err:
        harness.bus.enable_torque()
    assert err.value.servo_id == 2
    assert harness.reboots(2) == 0
    harness.bus.reboot(2)
    assert harness.reboots(2) == 1
    assert not harness.bus.read_state().hardware_errors.any()


def test_bus_watchdog_stops_the_servo_when_the_host_goes_silent(harness):
    start(harness, watchdog_s=0.1)
    harness.wait(0.3)  # silence longer than the watchdog
    for _ in range(10):
        harness.bus.write_goal_positions(np.full(N, 0.5))
        harness.wait(0.01)
    assert np.all(np.abs(harness.bus.read_state().positions) < 2 * TICK)


def test_non_finite_goals_are_refused_before_the_bus(harness):
    start(harness)
    goal = np.array([0.1, np.nan, 0.0, 0.0])
    with pytest.raises(ServoError, match="not finite") as err:
        harness.bus.write_goal_positions(goal)
    assert err.value.servo_id == 2


def test_torque_off_reaches_every_servo_even_when_one_is_dead(harness):
    start(harness)
    assert all(harness.torque(sid) for sid in IDS)
    harness.unplug(3)
    with pytest.raises(ServoError) as err:
        harness.bus.disable_torque()
    assert err.value.servo_id == 3
    assert not any(harness.torque(sid) for sid in (1, 2, 4))


def test_using_a_bus_before_connect_is_a_clear_error(harness):
    with pytest.raises(ServoError, match="connect"):
        harness.bus.read_state()


def test_a_closed_bus_is_a_clear_error(harness):
    harness.bus.connect()
    harness.bus.close()
    with pytest.raises(ServoError, match="not connected"):
        harness.bus.write_goal_positions(np.zeros(N))
