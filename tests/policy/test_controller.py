"""The run-time controller: control blend curves, reading the output back, damping, phases, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from _controller_oracle import STYLES, character_and_layout, identity_norm, oracle_network

from artimo.control.command import Control, ControlConfig
from artimo.errors import ControlError
from artimo.motion import forward_kinematics
from artimo.policy.models.registry import ModelConfig, build_generator
from artimo.policy.models.transformer import TransformerConfig
from artimo.policy.runtime.command_ramp import CommandRamp
from artimo.policy.runtime.controller import BlendCurve, Controller, ControllerConfig, activate_curve
from artimo.policy.runtime.generate import TorchNetwork

FPS = 30.0


@pytest.fixture(scope="module")
def setup():
    return character_and_layout()


def make(setup, net=None, **cfg) -> Controller:
    ch, lay = setup
    return Controller(net or oracle_network(lay), lay, identity_norm(lay), ch, ControllerConfig(**cfg))


def speeds(ctl: Controller, rollout) -> np.ndarray:
    r = rollout.array("root_position")
    return np.linalg.norm(np.diff(r, axis=0), axis=1) * ctl.fps


def test_activate_curve_matches_formula_and_ends():
    r = np.linspace(0, 1, 7)
    for bias in (0.2, 0.5, 0.8):
        w = activate_curve(r, bias, 0.25, 0.75)
        expect = 0.25 + 0.5 * (1 - (1 - r ** (1 - bias)) ** bias)
        np.testing.assert_allclose(w, expect)
        assert w[0] == pytest.approx(0.25) and w[-1] == pytest.approx(0.75)
        assert np.all(np.diff(w) > 0)
    # a larger bias rises earlier
    assert activate_curve(0.5, 0.8) > activate_curve(0.5, 0.5) > activate_curve(0.5, 0.2)
    with pytest.raises(ControlError):
        BlendCurve(bias=1.0)


def test_walk_command_reaches_the_commanded_velocity(setup):
    ctl = make(setup)
    walk = ControlConfig().walk_speed
    ro = ctl.run([Control()] * 30 + [Control(stick=(0.0, 1.0), heading=0.3)] * 90)
    s = speeds(ctl, ro)
    assert s[:30].max() < 1e-6  # standing: no drift at all
    t90 = int(np.argmax(s[30:] >= 0.9 * walk)) / FPS
    assert 0.0 < t90 < 1.0
    np.testing.assert_allclose(s[-30:], walk, rtol=0.03)
    d = np.diff(ro.array("root_position"), axis=0)[-10:]
    heading = np.arctan2(d[:, 0], d[:, 2])
    np.testing.assert_allclose(heading, 0.3, atol=0.02)  # travels along the heading
    # and faces it (no facing given: face the direction of travel)
    assert abs(math.remainder(ro.poses[-1].root_yaw - 0.3, 2 * math.pi)) < math.radians(3)


def test_running_is_faster_and_facing_can_differ_from_travel(setup):
    ctl = make(setup)
    ro = ctl.run([Control(stick=(1.0, 0.0), facing=0.0, run=True)] * 90)
    s = speeds(ctl, ro)
    np.testing.assert_allclose(s[-20:], ControlConfig().run_speed, rtol=0.03)
    d = ro.array("root_position")[-1] - ro.array("root_position")[-20]
    assert d[0] < 0 and abs(d[2]) < 0.05 * abs(d[0])  # stick right at heading 0 = -X
    assert abs(math.remainder(ro.poses[-1].root_yaw, 2 * math.pi)) < math.radians(3)  # still faces +Z


def test_heading_follows_a_turn(setup):
    ctl = make(setup)
    controls = [Control(stick=(0, 1), heading=0.0)] * 30
    controls += [Control(stick=(0, 1), heading=math.radians(90) * i / 60) for i in range(60)]
    controls += [Control(stick=(0, 1), heading=math.radians(90))] * 30
    ro = ctl.run(controls)
    yaw = np.array([p.root_yaw for p in ro.poses])
    assert abs(math.degrees(math.remainder(yaw[-1] - math.pi / 2, 2 * math.pi))) < 2.0
    # during the turn the facing lags the command by a bounded angle
    cmd = np.array([c.heading for c in controls])
    lag = np.degrees(np.abs(np.remainder(yaw[1:] - cmd + np.pi, 2 * np.pi) - np.pi))
    assert lag[30:90].max() < 25.0


def test_standing_damps_a_drifting_root_update(setup):
    _, lay = setup
    ctl = make(setup, net=oracle_network(lay, root_bias=0.01))  # the network wants to move 0.3 m/s
    ro = ctl.run([Control()] * 60)
    assert np.abs(ro.array("root_position")[-1] - ro.array("root_position")[0]).max() < 1e-9
    ctl.reset()
    ro = ctl.run([Control(stick=(0, 1))] * 60)
    assert np.linalg.norm(ro.array("root_position")[-1] - ro.array("root_position")[0]) > 1.0


def test_phases_advance_on_the_unit_circle(setup):
    _, lay = setup
    ctl = make(setup, net=oracle_network(lay, phase_step=0.04))
    start, amp0 = ctl.phi.copy(), ctl.amp.copy()
    # the start: left sensors at phase 0, right ones half a cycle later, typical amplitudes
    right = [i for i, s in enumerate(lay.contact_sensors) if s.endswith("_R")]
    np.testing.assert_allclose(np.remainder(start[0, right] - start[0, 0], 1.0), 0.5)
    assert np.all(amp0 > 0)
    for _ in range(10):
        ctl.step(Control(stick=(0, 1)))
    # zero predicted state: a pure advance of 0.04 cycles per frame on every key
    np.testing.assert_allclose(np.remainder(ctl.phi - start - 0.4 + 0.5, 1.0) - 0.5, 0.0, atol=1e-6)
    np.testing.assert_allclose(np.remainder(np.diff(ctl.h_phi[-4:, 0]) + 0.5, 1.0) - 0.5, 0.04, atol=1e-6)
    # the oracle predicts zero amplitude: the floor holds half the typical amplitude
    np.testing.assert_allclose(ctl.amp, 0.5 * amp0, rtol=1e-9)
    off = make(setup, net=oracle_network(lay, phase_step=0.04), phase_amplitude_floor=0.0)
    off.step(Control())
    assert np.all(off.amp == 0.0)


def test_pose_is_kept_on_its_root_and_inputs_are_clipped(setup):
    ch, lay = setup
    seen = []
    torch.manual_seed(2)
    g = build_generator(ModelConfig(transformer=TransformerConfig(blocks=1, width=32, dense_layers=2)), lay)
    net = TorchNetwork(g)

    def spy(x):
        seen.append(x.copy())
        return net(x)

    ctl = Controller(spy, lay, identity_norm(lay), ch, ControllerConfig(input_clip=3.0))
    for _ in range(5):
        ctl.step(Control(stick=(0.2, 1.0)))
        np.testing.assert_allclose(ctl.pos[0, [0, 2]], ctl.root[[0, 2]], atol=1e-9)  # hips above the root
        assert abs(math.remainder(ctl.body.facing(ctl.pos) - ctl.yaw, 2 * math.pi)) < 1e-6
    assert max(np.abs(x).max() for x in seen) <= 3.0


def test_style_weights_reach_the_network(setup):
    _, lay = setup
    seen = []
    oracle = oracle_network(lay)

    def spy(x):
        seen.append(x.copy())
        return oracle(x)

    ctl = make(setup, net=spy, style_mixing="labels")  # the paper's mixing: the weights are the input's labels
    ctl.run([Control(styles={"happy": 0.3, "tired": 0.7})] * 40)
    act = lay.x["actions"]
    a = 5 + len(STYLES)
    last_key = seen[-1][act.start:act.stop].reshape(lay.keys, a)
    np.testing.assert_allclose(last_key[:, 5:], [[0.3, 0.0, 0.7]] * lay.keys, atol=1e-3)
    first = seen[0][act.start:act.stop].reshape(lay.keys, a)
    assert first[0, 6] == 1.0 and first[-1, 6] == 0.0  # past keys: the default "normal"; horizon: commanded


def test_random_model_keeps_bone_lengths_and_bvh_pose_matches_the_state(setup):
    ch, lay = setup
    torch.manual_seed(1)
    g = build_generator(ModelConfig(transformer=TransformerConfig(blocks=1, width=32, dense_layers=2)), lay)
    with torch.no_grad():
        for prm in g.parameters():
            prm.mul_(0.05)  # a small random model: outputs near the (identity) mean
    ctl = Controller(TorchNetwork(g), lay, identity_norm(lay), ch)
    ro = ctl.run([Control(stick=(0.5, 0.5))] * 20)
    motion = ro.motion()
    assert motion.num_frames == 21
    _, pos = forward_kinematics(ch.skeleton, motion.rotations, motion.translations)
    js = list(ch.state_joints())
    np.testing.assert_allclose(pos[:, js], ro.array("positions"), atol=1e-9)
    parents = ch.skeleton.parents
    kids = [j for j in js[1:]]
    lengths = np.linalg.norm(pos[:, kids] - pos[:, [parents[j] for j in kids]], axis=-1)
    np.testing.assert_allclose(lengths, np.linalg.norm(ch.translations[kids], axis=-1)[None].repeat(21, 0), atol=1e-9)
    q = motion.rotations
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-9)


def test_nan_from_the_network_stops_the_rollout(setup):
    _, lay = setup
    oracle = oracle_network(lay)
    calls = []

    def bad(x):
        calls.append(1)
        y = oracle(x)
        if len(calls) == 5:
            y[lay.y["pose"].start + 3] = np.nan
        return y

    ctl = make(setup, net=bad)
    for _ in range(4):
        ctl.step(Control(stick=(0, 1)))
    before = ctl.pos.copy()
    with pytest.raises(ControlError, match=r"frame 4: the network returned NaN.*pose\..*fwd_x"):
        ctl.step(Control(stick=(0, 1)))
    np.testing.assert_array_equal(ctl.pos, before)  # nothing of the bad frame applied
    assert ctl.frame == 4


def test_bad_controls_are_refused_or_clamped(setup):
    ctl = make(setup)
    with pytest.raises(ControlError, match=r"control.stick\[1\].*finite"):
        ctl.step(Control(stick=(0.0, float("nan"))))
    with pytest.raises(ControlError, match="unknown style 'angry'"):
        ctl.step(Control(styles={"angry": 1.0}))
    ro = ctl.run([Control(stick=(30.0, 0.0), styles={"happy": 7.0})] * 60)  # clamped to the unit disc
    np.testing.assert_allclose(speeds(ctl, ro)[-10:], ControlConfig().walk_speed, rtol=0.03)
    strict = make(setup, control=ControlConfig(out_of_range="refuse"))
    with pytest.raises(ControlError, match="outside the unit disc"):
        strict.step(Control(stick=(2.0, 0.0)))
    with pytest.raises(ControlError, match="exceeds max_speed"):
        strict.step(Control(velocity=(10.0, 0.0)))


def test_layout_of_another_skeleton_is_refused(setup):
    _, lay = setup
    from _controller_oracle import bandai_skeleton, random_motion

    from artimo.motion import BANDAI, Skeleton
    from artimo.policy.runtime.character import Character

    sk = bandai_skeleton()
    names = tuple(n.replace("Toes_R", "ToesR") for n in sk.names)
    other = Skeleton(names, sk.parents, sk.offsets, sk.channels, sk.end_sites)
    m = random_motion(sk, frames=2)
    with pytest.raises(ControlError, match="state joints"):
        Controller(oracle_network(lay), lay, identity_norm(lay),
                   Character(other, BANDAI.__class__(**{**BANDAI.__dict__, "contact_joints": ("Foot_L",)}),
                             m.rotations[0], m.translations[0]), ControllerConfig())


def test_a_stop_command_slows_the_root_down_instead_of_stopping_it_dead(setup):
    _, lay = setup
    # the network keeps moving 0.3 m/s; LMP's curves and no command ramp, so that the stop reaches the damping at
    # once and the oracle slows over a few frames by itself (test_transitions.py checks a ramped stop)
    lmp = {"position": BlendCurve(0.5), "direction": BlendCurve(0.6), "velocity": BlendCurve(0.7),
           "actions": BlendCurve(0.7)}
    ctl = make(setup, net=oracle_network(lay, root_bias=0.01), command_ramp=CommandRamp(), **lmp)
    ro = ctl.run([Control(stick=(0, 1))] * 30 + [Control()] * 45)
    s = speeds(ctl, ro)
    before = s[28]
    assert before > 0.2
    engage = round(ctl.config.standing_engage_s * FPS)
    # the damping engages linearly: after the stop the speed falls frame by frame, not to 0 at once
    assert 0.5 * before < s[30] < before and s[30 + engage // 2] < s[30]
    assert s[30 + engage + 1 :].max() < 1e-9  # and then the character stands still
    # a move command releases the damping at once
    ro = ctl.run([Control(stick=(0, 1))] * 3)
    assert speeds(ctl, ro)[-1] > 0.2
