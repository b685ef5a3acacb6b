"""The transition measures (jerk, speed, response time, heading lag, sway) and the command ramp,
against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _controller_oracle import character_and_layout, identity_norm, oracle_network

from artimo.control.command import Control
from artimo.errors import ConfigError
from artimo.policy.evaluation.motion_quality import QualityError
from artimo.policy.evaluation.transitions import (
    facing_yaw,
    heading_lag_deg,
    horizontal_speed,
    joint_jerk,
    sway,
    time_below,
    time_to_fraction,
    travel_yaw,
)
from artimo.policy.runtime.command_ramp import CommandRamp, ramp_packed, ramp_velocity
from artimo.policy.runtime.controller import Controller, ControllerConfig

FPS = 30.0


def test_jerk_of_cubic_paths_is_their_constant_third_derivative() -> None:
    t = np.arange(40) / FPS
    coef = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, 0.0], [4.0, 0.0, -1.0]])  # per joint, per axis: p = c t^3 + ...
    p = coef[None] * t[:, None, None] ** 3 + 0.3 * t[:, None, None] ** 2 - t[:, None, None]
    expected = np.linalg.norm(6 * coef, axis=-1).mean()  # |d3p/dt3| = |6 c|, averaged over the joints
    j = joint_jerk(p, FPS)
    assert j.shape == (37,)
    np.testing.assert_allclose(j, expected, rtol=1e-6)
    np.testing.assert_allclose(joint_jerk(np.repeat(p[:, :1], 2, 1) * 0 + 2.0, FPS), 0.0, atol=1e-9)
    with pytest.raises(QualityError):
        joint_jerk(p[:3], FPS)


def test_jerk_of_a_velocity_step_is_the_step_times_fps_squared() -> None:
    v = np.r_[np.zeros(10), np.full(10, 1.5)]  # m/s along x, a step at frame 10
    x = np.r_[0.0, np.cumsum(v) / FPS]
    p = np.stack([x, np.zeros_like(x), np.zeros_like(x)], -1)[:, None]
    j = joint_jerk(p, FPS)
    # the frame steps grow by dv / fps once; their second difference is +-dv / fps: jerk dv fps^2, twice
    np.testing.assert_allclose(j[j > 1e-6], 1.5 * FPS**2, rtol=1e-9)
    assert np.count_nonzero(j > 1e-6) == 2


def test_horizontal_speed_of_a_straight_line_ignores_height_and_smoothing() -> None:
    t = np.arange(60) / FPS
    path = np.stack([0.6 * t, np.sin(7 * t), 0.8 * t], -1)  # 1 m/s horizontally, bobbing up and down
    for window in (0.0, 0.5, 1.0):
        np.testing.assert_allclose(horizontal_speed(path, FPS, window), 1.0, rtol=1e-9)


def test_horizontal_speed_averages_the_step_sway() -> None:
    t = np.arange(120) / FPS
    path = np.stack([t + 0.02 * np.sin(2 * np.pi * 2 * t), np.zeros_like(t), np.zeros_like(t)], -1)  # 2 Hz sway
    raw, smooth = horizontal_speed(path, FPS, 0.0), horizontal_speed(path, FPS, 0.5)
    assert raw[20:-20].std() > 0.15 and abs(smooth[20:-20] - 1.0).max() < 0.02


def test_time_to_fraction_finds_the_first_crossing() -> None:
    speed = np.r_[np.zeros(30), np.linspace(0, 1.2, 31), np.full(30, 1.2)]  # a 1 s ramp from frame 30
    # 90 % of 1.2 m/s: 1.08 m/s, 0.9 s into the ramp (frame 57), counted from the command at frame 30
    assert time_to_fraction(speed, FPS, 30, 1.2) == pytest.approx(27 / FPS)
    assert math.isnan(time_to_fraction(speed, FPS, 30, 2.0))
    stop = speed[::-1]  # from 1.2 m/s at frame 0 down to 0 at frame 60
    assert time_below(stop, FPS, 0, 0.12) == pytest.approx(57 / FPS) and math.isnan(time_below(stop, FPS, 0, -1.0))


def test_heading_lag_of_a_delayed_turn_is_rate_times_delay() -> None:
    t = np.arange(120) / FPS
    rate, delay = math.radians(45), 0.2
    for sign in (1, -1):
        cmd = sign * rate * t
        actual = sign * rate * np.maximum(t - delay, 0) + 2 * math.pi  # a full turn apart: wrapping
        lag = heading_lag_deg(cmd, actual, sign)
        np.testing.assert_allclose(lag[30:], 45 * delay, atol=1e-9)
        np.testing.assert_allclose(heading_lag_deg(actual, cmd, sign)[30:], -45 * delay, atol=1e-9)


def _body(yaw: np.ndarray, root: np.ndarray) -> np.ndarray:
    """Hips and shoulders (left, right, left, right) of a body at ``root`` facing ``yaw``: ``(F, 4, 3)``."""
    fwd = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], -1)
    left = np.stack([np.cos(yaw), np.zeros_like(yaw), -np.sin(yaw)], -1)  # +X when facing +Z (y up, right-handed)
    up = np.array([0.0, 1.0, 0.0])
    assert np.allclose(np.cross(up, fwd), left)
    return np.stack([root + 0.1 * left + up, root - 0.1 * left + up, root + 0.2 * left + 1.5 * up,
                     root - 0.2 * left + 1.5 * up], 1)


def test_facing_and_travel_yaw_of_a_circle() -> None:
    t = np.arange(90) / FPS
    w, r = 0.8, 2.0  # rad/s counter-clockwise seen from above, on a circle of 2 m
    ang = w * t
    root = np.stack([r * (1 - np.cos(ang)), np.zeros_like(t), r * np.sin(ang)], -1)  # starts at 0 going +Z
    face = facing_yaw(_body(ang, root), 0, 1, 2, 3)
    assert np.abs(heading_lag_deg(ang, face, 1)).max() < 1e-6
    travel = travel_yaw(root, FPS, 0.0)
    assert np.abs(heading_lag_deg(ang, travel, 1))[1:-1].max() < 0.1  # central differences: (w / fps)^2 / 6


def test_sway_of_hips_on_a_circle() -> None:
    t = np.arange(120) / FPS  # one whole cycle of 4 s
    p = np.zeros((120, 3, 3))
    p[:, 0, 0], p[:, 0, 2] = 0.004 * np.cos(2 * np.pi * 0.25 * t), 0.004 * np.sin(2 * np.pi * 0.25 * t)
    s = sway(p, FPS, 0)
    assert s.hips_mm == pytest.approx(4.0, rel=1e-3) and s.frames == 120
    speed = 0.004 * 2 * np.pi * 0.25  # m/s of the hips, the two other joints still
    assert s.joint_speed_mm_s == pytest.approx(1000 * speed / 3, rel=1e-3)
    assert sway(np.ones((10, 2, 3)), FPS, 0).hips_mm == 0.0


def test_ramp_limits_the_change_per_frame() -> None:
    ramp = CommandRamp(accel_m_s2=6.0, decel_m_s2=3.0)
    v, seen = np.array([0.0, 0.0, 2.8]), []
    for _ in range(40):
        v = ramp_velocity(v, np.zeros(3), ramp, FPS)
        seen.append(v[2])
    steps = -np.diff(np.r_[2.8, seen])
    assert np.allclose(steps[:28], 0.1) and seen[27] == pytest.approx(0.0, abs=1e-12) and seen[-1] == 0.0  # 2.8 / 0.1
    up = ramp_velocity(np.zeros(3), np.array([0.0, 0.0, 1.2]), ramp, FPS)
    assert up[2] == pytest.approx(0.2)
    turn = ramp_velocity(np.array([1.2, 0.0, 0.0]), np.array([0.0, 0.0, 1.2]), ramp, FPS)  # same speed: accel limit
    assert np.linalg.norm(turn - [1.2, 0, 0]) == pytest.approx(0.2)
    free = ramp_velocity(np.zeros(3), np.array([0.0, 0.0, 1.2]), CommandRamp(decel_m_s2=3.0), FPS)
    assert np.array_equal(free, [0.0, 0.0, 1.2])
    with pytest.raises(ConfigError):
        CommandRamp(decel_m_s2=-1.0)
    with pytest.raises(ConfigError):
        CommandRamp(settle_m_s2=float("nan"))


def test_ramp_settles_slower_under_its_knee() -> None:
    ramp = CommandRamp(decel_m_s2=3.0, settle_m_s2=0.6, settle_below_m_s=0.7)
    v, speeds = np.array([0.0, 0.0, 1.2]), []
    while v[2] > 0:
        v = ramp_velocity(v, np.zeros(3), ramp, FPS)
        speeds.append(v[2])
    steps = -np.diff(np.r_[1.2, speeds])
    # 0.1 m/s a frame while the speed before the step is above 0.7 m/s (1.2 -> 0.7: 5 frames), then 0.02
    assert np.allclose(steps[:5], 0.1) and np.allclose(steps[5:-1], 0.02) and len(speeds) == 5 + 35


def test_ramp_of_packed_controls_keeps_the_other_columns() -> None:
    control = np.array([[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.5, 0.5]])
    out, vel = ramp_packed(control, np.array([[0.0, 0.0, 2.8]]), CommandRamp(decel_m_s2=3.0), FPS)
    assert np.allclose(vel, [[0.0, 0.0, 2.7]]) and out[0, 3] == pytest.approx(2.7)
    assert np.array_equal(out[:, 4:], control[:, 4:])
    same, _ = ramp_packed(control, np.zeros((1, 3)), CommandRamp(), FPS)
    assert same is control


def _oracle_controller(ramp: CommandRamp) -> Controller:
    ch, lay = character_and_layout()
    return Controller(oracle_network(lay), lay, identity_norm(lay), ch, ControllerConfig(command_ramp=ramp))


def test_a_ramped_stop_equals_the_same_ramp_written_into_the_controls() -> None:
    ramp = CommandRamp(decel_m_s2=3.0)
    with_ramp, without = _oracle_controller(ramp), _oracle_controller(CommandRamp())
    speed = with_ramp.config.control.walk_speed
    controls = [Control(stick=(0.0, 1.0))] * 40 + [Control()] * 30
    a = with_ramp.run(controls)
    # the same stop with the ramp computed here: the speed falls by 3 m/s^2 / 30 fps per frame
    ramped = [max(speed - 0.1 * (i + 1), 0.0) for i in range(30)]
    b = without.run([Control(stick=(0.0, 1.0))] * 40 + [Control(velocity=(0.0, s)) if s > 0 else Control()
                                                       for s in ramped])
    np.testing.assert_allclose(a.array("positions"), b.array("positions"), atol=1e-9)
    assert not np.allclose(a.array("positions"), _oracle_controller(CommandRamp()).run(controls).array("positions"))


def test_an_inactive_ramp_passes_the_command_through() -> None:
    ctl = _oracle_controller(CommandRamp())
    assert not ctl.config.command_ramp.active
    ctl.step(Control(stick=(0.0, 1.0), run=True))
    assert np.array_equal(ctl.command_velocity, [0.0, 0.0, ctl.config.control.run_speed])  # at once, not ramped
    ctl.step(Control())
    assert np.array_equal(ctl.command_velocity, np.zeros(3))


def test_a_crowd_ramps_its_controls_as_the_controller(tmp_path) -> None:
    from _controller_oracle import tiny_checkpoint

    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.runtime.character import read_character
    from artimo.policy.runtime.crowd import CrowdController, TorchFrame
    from artimo.policy.runtime.frame_graph import ControllerFrame
    from artimo.policy.runtime.generate import TorchNetwork

    ckpt = tiny_checkpoint(tmp_path)
    g, lay, norm = load_generator(ckpt)
    cfg = ControllerConfig(command_ramp=CommandRamp(accel_m_s2=4.0, decel_m_s2=2.0), style_mixing="labels")
    ctl = Controller(TorchNetwork(g, jit=False), lay, norm, read_character(ckpt), cfg)
    crowd = CrowdController(TorchFrame(ControllerFrame(ctl, g)), ctl, 2)
    controls = [Control(stick=(0.0, 1.0), run=True)] * 20 + [Control()] * 10
    for c in controls:
        a, b = ctl.step(c), crowd.step([c, c]).pose(1)
        np.testing.assert_allclose(b.positions, a.positions, atol=1e-6)
        assert np.allclose(crowd.command_velocity[0], ctl.command_velocity)
    up = min(20 * 4.0 / 30, ctl.config.control.run_speed)  # 20 frames at 4 m/s^2, then 10 at 2 m/s^2 down
    assert np.linalg.norm(ctl.command_velocity) == pytest.approx(up - 10 * 2.0 / 30)
