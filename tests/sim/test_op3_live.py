"""The servo humanoid (OP3 layout) in the live loop: the shared control law, the servo lead, the
generator's contacts, and the physical outcome on real walks and on the shipped model's motion."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from sim_factory import op3_standing_qpos

from artimo.control.command import Control
from artimo.motion import BANDAI, read_bvh
from artimo.robots import op3 as robot
from artimo.sim.live.loop import ControllerSource, LiveConfig, LiveLoop, PlaybackSource
from artimo.sim.live.tracking import Op3Tracker
from artimo.sim.op3.model import Op3Indices, build_op3_model
from artimo.sim.op3.tracking import Op3AssistConfig, Op3Controller, Op3PDConfig


def test_controller_assist_is_capped_and_strict_applies_none():
    model = build_op3_model()
    idx = Op3Indices.of(model)
    data = mujoco.MjData(model)
    data.qpos[:] = op3_standing_qpos(model, idx)
    mujoco.mj_forward(model, data)
    cfg = Op3PDConfig(assist=Op3AssistConfig(kp=1e4, kd=0.0, kp_rot=1e5, kd_rot=0.0))
    law = Op3Controller(model, cfg)
    tilt = np.array([math.cos(0.3), math.sin(0.3), 0.0, 0.0])  # 34 degrees about x
    wrench = law.apply(data, robot.stand_pose(), data.qpos[0:3] + [0.5, 0.0, 0.0], tilt, np.zeros(6))
    weight = np.sum(model.body_mass) * 9.81
    assert np.linalg.norm(wrench[:3]) == pytest.approx(0.3 * weight)  # at the force cap
    assert np.linalg.norm(wrench[3:]) == pytest.approx(cfg.assist.max_torque)  # at the torque cap
    assert wrench[0] > 0 and wrench[3] > 0  # toward the reference
    R = data.xmat[1].reshape(3, 3)
    np.testing.assert_allclose(data.qfrc_applied[:3], wrench[:3])
    np.testing.assert_allclose(data.qfrc_applied[3:6], R.T @ wrench[3:])  # body-frame rotational dofs
    assert np.all(data.ctrl >= model.actuator_ctrlrange[:, 0]) and np.all(data.ctrl <= model.actuator_ctrlrange[:, 1])
    strict = Op3Controller(model, Op3PDConfig(strict=True))
    assert np.all(strict.apply(data, robot.stand_pose(), data.qpos[0:3] + 0.5, tilt, np.zeros(6)) == 0)
    assert np.all(data.qfrc_applied == 0)


def _arm_swing_error(lead: bool) -> float:
    """RMS error (rad) of the shoulders swinging 0.6 rad at 1.5 Hz while the robot stands."""
    model = build_op3_model()
    idx = Op3Indices.of(model)
    tracker = Op3Tracker(model, idx.qpos, idx.dof, Op3PDConfig(), fps=30.0, lead=lead)
    stand = op3_standing_qpos(model, idx)
    tracker.reset(stand)
    arms = [idx.qpos[robot.joint_index(n)] for n in ("r_sho_pitch", "l_sho_pitch")]
    err = []
    for f in range(1, 61):
        q = stand.copy()
        q[arms] = 0.6 * math.sin(2 * math.pi * 1.5 * f / 30.0)
        tracker.step(q)
        if f > 15:
            err.append(tracker.data.qpos[arms] - q[arms])
    return float(np.sqrt(np.mean(np.square(err))))


def test_servo_lead_cancels_most_of_the_servo_lag():
    # (damping qdot + armature qddot) / kp on the command: the XM430-like servo (kp 21.1, damping
    # 1.084) otherwise trails a 1.5 Hz swing by tens of degrees (its time constant is 50 ms)
    plain, led = _arm_swing_error(False), _arm_swing_error(True)
    assert plain > 0.15, plain
    assert led < 0.4 * plain, (led, plain)


def test_controller_source_gives_the_generators_contacts_in_profile_order(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))
    from _controller_oracle import tiny_checkpoint

    from artimo.policy.runtime.generate import GenerateConfig, load_controller

    src = ControllerSource(load_controller(GenerateConfig(checkpoint=str(tiny_checkpoint(tmp_path)))))
    src.reset()
    src.step(Control(stick=(0.0, 1.0)))
    pose = src.controller.pose()
    sensors = list(src.controller.layout.contact_sensors)
    expect = np.array([pose.contacts[sensors.index(n)] > 0.5 for n in src.profile.contact_joints])
    np.testing.assert_array_equal(src.contacts, expect)
    from _prepare_synth import walking_motion

    assert PlaybackSource(walking_motion(seconds=1.0), BANDAI).contacts is None  # labelled from the pose


def _walk(loop: LiveLoop, controls) -> tuple[list, float]:
    infos = [loop.step(c) for c in controls]
    return infos, float(np.mean([i.assist_bw for i in infos]))


@pytest.mark.data
@pytest.mark.parametrize("name", ["dataset-2_walk_normal_002.bvh", "dataset-2_walk_normal_003.bvh",
                                  "dataset-2_walk_active_004.bvh", "dataset-2_walk_elderly_007.bvh",
                                  "dataset-2_walk_feminine_002.bvh", "dataset-2_walk_youthful_004.bvh"])
def test_op3_plays_real_walks_ten_seconds_without_falling(bandai_files, name):
    # before the servo lead and the soft assist: 002 fell at 6.0 s, 003 at 4.8 s, assist 0.27 bw; now
    # 0.04-0.07 bw (3 of 37 real walks still fall, see the report in benchmarks/results/play_loop.json)
    path = next((f for f in bandai_files if f.name == name), None)
    if path is None:
        pytest.fail(f"{name} is not in the shared data")
    loop = LiveLoop(PlaybackSource(read_bvh(path), BANDAI), LiveConfig(robot="op3", reset_after_fall_s=0.0))
    infos, assist = _walk(loop, [Control(stick=(0.0, 0.0 if f < 15 else 1.0)) for f in range(300)])
    fallen = [i.frame for i in infos if i.fallen]
    assert not fallen, f"fell at frame {fallen[0]}"
    assert assist < 0.1, assist  # body weights (the cap is 0.3)
    cmd = infos[-1].commanded_velocity[:2]
    sim = np.mean([i.measured_velocity[:2] for i in infos[45:]], axis=0)
    assert sim @ cmd / (np.linalg.norm(sim) * np.linalg.norm(cmd)) > math.cos(math.radians(30.0))
    assert np.linalg.norm(sim) > 0.3 * np.linalg.norm(cmd), (sim, cmd)


def test_op3_follows_the_shipped_generator_walking_and_turning_without_falling():
    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller

    if not default_checkpoint().exists():
        pytest.fail(f"the shipped model is missing at {default_checkpoint()}")
    src = ControllerSource(load_controller(GenerateConfig()))
    loop = LiveLoop(src, LiveConfig(robot="op3", reset_after_fall_s=0.0))
    # stand, walk 0.84 m/s, then turn 86 degrees at 4 s; 10 s in all
    controls = [Control(stick=(0.0, 0.0 if f < 15 else 0.7), heading=0.0 if f < 120 else 1.5) for f in range(300)]
    infos, assist = _walk(loop, controls)
    fallen = [i.frame for i in infos if i.fallen]
    assert not fallen, f"fell at frame {fallen[0]}"  # before: at 1.9 s
    assert assist < 0.1, assist  # measured 0.04 body weights (before: 0.29, at the cap)
    late = np.mean([i.measured_velocity[:2] for i in infos[-60:]], axis=0)
    cmd = infos[-1].commanded_velocity[:2]
    assert late @ cmd / (np.linalg.norm(late) * np.linalg.norm(cmd)) > math.cos(math.radians(35.0)), (late, cmd)


@pytest.mark.data
def test_playback_of_a_take_that_starts_mid_stride_starts_on_both_feet(bandai_files):
    from artimo.motion import forward_kinematics

    path = next((f for f in bandai_files if f.name == "dataset-2_walk_masculine_015.bvh"), None)
    if path is None:
        pytest.fail("dataset-2_walk_masculine_015.bvh is not in the shared data")
    motion = read_bvh(path)
    feet = [motion.skeleton.index(n) for n in BANDAI.contact_joints]

    def lift(rot, tr) -> float:  # m, the higher foot's lowest contact joint above the take's floor
        _, p = forward_kinematics(motion.skeleton, rot[None], tr[None])
        h = p[0, feet, 1] - floor
        return float(max(h[:2].min(), h[2:].min()))

    _, everything = forward_kinematics(motion.skeleton, motion.rotations, motion.translations)
    floor = float(everything[:, feet, 1].min())
    assert lift(motion.rotations[0], motion.translations[0]) > 0.04  # the take's first frame: a foot 5 cm up
    src = PlaybackSource(motion, BANDAI)
    assert lift(*src.reset()) < 0.015 and src.frame > 0
    # and the OP3 walks it 10 s (started on frame 0 it fell at 1.3 s)
    loop = LiveLoop(src, LiveConfig(robot="op3", reset_after_fall_s=0.0))
    infos, assist = _walk(loop, [Control(stick=(0.0, 0.0 if f < 15 else 1.0)) for f in range(300)])
    assert not any(i.fallen for i in infos), [i.frame for i in infos if i.fallen][:1]
    assert assist < 0.1, assist  # measured 0.05 body weights


def test_an_op3_recording_keeps_the_generators_contacts(tmp_path):
    import json

    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller

    if not default_checkpoint().exists():
        pytest.fail(f"the shipped model is missing at {default_checkpoint()}")
    src = ControllerSource(load_controller(GenerateConfig()))
    loop = LiveLoop(src, LiveConfig(robot="op3", clips_dir=str(tmp_path / "clips")))
    loop.toggle_recording()
    seen = []
    for f in range(40):
        loop.step(Control(stick=(0.0, 0.0 if f < 10 else 0.7)))
        seen.append(src.contacts)
    loop.toggle_recording()
    loop.wait_for_recording(120.0)
    assert loop.recording.startswith("saved"), loop.recording
    metrics = json.loads((loop.last_clip / "metrics.json").read_text())["op3"]
    # the whole-clip retargeting of the recording used the generator's contacts, not its own labels
    np.testing.assert_allclose(metrics["contact_share"], np.mean(seen, axis=0), atol=1e-12)
    assert not metrics["fell"] and metrics["assist_force_mean_bw"] < 0.1
    assert loop.recording.endswith("; op3: no fall)"), loop.recording
    assert (loop.last_clip / "op3.npz").exists()
