"""The live pipeline of ``artimo play`` without a viewer: sources, streaming tracking, recording."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))

from _prepare_synth import walking_motion

from artimo.control.command import Control
from artimo.motion import BANDAI, read_bvh
from artimo.sim.live.loop import LiveConfig, LiveLoop, PlaybackSource
from artimo.sim.live.tracking import pose_to_qpos


@pytest.fixture(scope="module")
def walk():
    return walking_motion(seconds=2.0, swing_deg=20.0)


def test_playback_follows_the_commanded_velocity_and_heading(walk):
    # the synthetic take's feet never stand still (its legs swing under a moving root): it glides, its
    # ground point moved with the commanded velocity, turned to the heading (real takes: see below)
    from artimo.motion import forward_kinematics
    from artimo.motion.rotations import quat_slerp

    src = PlaybackSource(walk, BANDAI, response_s=0.3)
    hips = walk.skeleton.index("Hips")
    src.reset()
    heading = math.radians(90.0)  # +X in the library frame
    poses = [src.step(Control(stick=(0.0, 1.0), heading=heading)) for _ in range(60)]  # 60 deg/s
    hp = [forward_kinematics(walk.skeleton, r[None], t[None])[1][0, hips] for r, t in poses]
    late = (hp[-1] - hp[-16]) * 30.0 / 15.0  # m/s over the last half second
    assert src.clip_speed == pytest.approx(1.2, abs=0.01) and src.glide  # the synthetic take walks at 1.2 m/s
    assert late[0] == pytest.approx(1.2, abs=0.1) and abs(late[2]) < 0.1  # travelling +X at the command
    R, _ = forward_kinematics(walk.skeleton, poses[-1][0][None], poses[-1][1][None])
    fwd = R[0, hips] @ np.array([0.0, 0.0, 1.0])
    assert math.atan2(fwd[0], fwd[2]) == pytest.approx(heading, abs=0.02)  # turned to face +X
    # the joint angles are the clip's at the playback phase
    f0 = math.floor(src.phase)
    expect = quat_slerp(walk.rotations[f0, 5:], walk.rotations[f0 + 1, 5:], src.phase - f0)
    np.testing.assert_allclose(poses[-1][0][5:], expect, atol=1e-9)


def test_pose_to_qpos_unwraps_hinges_across_pi(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI))
    h = loop.humanoid
    prev = pose_to_qpos(h, walk.rotations[0], walk.translations[0], None)
    shifted = prev.copy()
    shifted[7:] += 2 * np.pi  # the same pose, hinge angles one turn further
    again = pose_to_qpos(h, walk.rotations[0], walk.translations[0], shifted)
    np.testing.assert_allclose(again[7:], shifted[7:], atol=1e-9)


def test_measured_velocity_follows_the_command(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI))
    assert loop.tracker.substeps == 16
    still = [loop.step(Control()) for _ in range(20)]
    assert max(np.linalg.norm(f.measured_velocity[:2]) for f in still[10:]) < 0.2
    frames = [loop.step(Control(stick=(0.0, 1.0))) for _ in range(75)]
    late = frames[-30:]
    cmd = np.mean([f.commanded_velocity for f in late], axis=0)
    sim = np.mean([f.measured_velocity for f in late], axis=0)
    # library +Z (heading 0) is MuJoCo -Y
    np.testing.assert_allclose(cmd, [0.0, -1.2, 0.0], atol=1e-9)
    assert sim[1] == pytest.approx(-1.2, abs=0.25) and abs(sim[0]) < 0.25
    assert not any(f.fallen for f in late)
    assert all(f.gait == "walk" for f in late) and still[-1].gait == "stand"
    assert all(0 <= f.assist_bw <= 0.3 + 1e-6 for f in frames)  # the assist cap
    assert set(frames[0].timings_ms) == {"generator", "retarget", "physics"}
    json.dumps(frames[-1].to_json())


def test_strict_mode_uses_no_assist(walk):
    from artimo.sim.tracking.config import TrackConfig

    loop = LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(track=TrackConfig(strict=True)))
    frames = [loop.step(Control(stick=(0.0, 0.5))) for _ in range(15)]
    assert all(f.assist_bw == 0.0 for f in frames)


def test_recording_writes_the_record_clip_folder(walk, tmp_path):
    loop = LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(clips_dir=str(tmp_path / "clips")))
    loop.step(Control())
    loop.toggle_recording()
    for _ in range(24):
        info = loop.step(Control(stick=(0.0, 0.5)))
    assert info.recording == "on (24 frames)"
    loop.toggle_recording()
    loop.wait_for_recording()
    assert loop.recording.startswith("saved"), loop.recording
    clip = loop.last_clip
    names = {p.name for p in clip.iterdir()}
    assert {"reference.bvh", "filtered.bvh", "states.npz", "metrics.json", "config.json"} <= names
    ref = read_bvh(clip / "reference.bvh")
    assert ref.num_frames == 24 and ref.skeleton.names == walk.skeleton.names
    metrics = json.loads((clip / "metrics.json").read_text())
    assert metrics["frames"] == 24 and metrics["source"] == "artimo play"
    # the recording's status line says whether the body fell (the viewer shows it)
    assert loop.recording.endswith("(24 frames; humanoid: no fall)" if not metrics["fall"] else
                                   f"(24 frames; humanoid: fell at {metrics['fall_time_s']:.2f} s)"), loop.recording
    # tracked as `artimo record` tracks (its assist gains), not with the live loop's
    from artimo.sim.recording.recorder import RecordConfig

    saved = json.loads((clip / "config.json").read_text())
    assert saved["track"]["assist"]["kp"] == RecordConfig().track.assist.kp and saved["track"]["strict"] is False
    # nothing half-written beside it
    assert [p.name for p in (tmp_path / "clips").iterdir()] == [clip.name]


def test_reset_puts_the_body_back(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI))
    start = loop.data.qpos.copy()
    for _ in range(20):
        loop.step(Control(stick=(0.0, 1.0)))
    assert np.linalg.norm(loop.data.qpos[:2] - start[:2]) > 0.2
    loop.reset()
    np.testing.assert_allclose(loop.data.qpos, start, atol=1e-9)


def test_generator_source_runs_with_an_untrained_checkpoint(tmp_path):
    from _controller_oracle import tiny_checkpoint

    from artimo.policy.runtime.generate import GenerateConfig, load_controller
    from artimo.sim.live.loop import ControllerSource

    ckpt = tiny_checkpoint(tmp_path)
    src = ControllerSource(load_controller(GenerateConfig(checkpoint=str(ckpt))), trained=False)
    loop = LiveLoop(src)
    frames = [loop.step(Control(stick=(0.0, 1.0), styles={"happy": 0.5, "tired": 0.5})) for _ in range(10)]
    assert frames[-1].styles == {"happy": 0.5, "tired": 0.5}
    np.testing.assert_allclose(frames[-1].commanded_velocity, [0.0, -1.2, 0.0], atol=1e-9)
    assert all(np.isfinite(f.measured_velocity).all() for f in frames)


def test_op3_loop_retargets_and_tracks(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(robot="op3"))
    assert loop.model.nu == 20
    frames = [loop.step(Control(stick=(0.0, 0.5))) for _ in range(20)]
    scale = loop.retargeter.scale
    assert 0.2 < scale < 0.6  # the OP3 is a small robot
    np.testing.assert_allclose(frames[-1].commanded_velocity, [0.0, -0.6 * scale, 0.0], atol=1e-9)
    assert all(f.timings_ms["retarget"] > 0 for f in frames)
    assert all(np.isfinite(f.measured_velocity).all() for f in frames)


def test_fall_is_low_or_tipped_over(walk):
    loop = LiveLoop(PlaybackSource(walk, BANDAI))
    ref = loop.reference_qpos.copy()
    assert not loop._fallen(ref, ref)
    low = ref.copy()
    low[2] *= 0.5
    assert loop._fallen(low, ref)
    tipped = ref.copy()
    q = np.empty(4)
    import mujoco

    mujoco.mju_axisAngle2Quat(q, np.array([1.0, 0.0, 0.0]), np.radians(70.0))
    mujoco.mju_mulQuat(tipped[3:7], q, ref[3:7])  # 70 degrees about world X
    assert loop._fallen(tipped, ref)
    mujoco.mju_axisAngle2Quat(q, np.array([1.0, 0.0, 0.0]), np.radians(40.0))
    mujoco.mju_mulQuat(tipped[3:7], q, ref[3:7])
    assert not loop._fallen(tipped, ref)


@pytest.mark.data
def test_real_walk_take_follows_the_command_without_falling(bandai_files):
    # a straight walk: a turning take (walk-turn-left) played straight is no plausible motion any more
    take = next(p for p in bandai_files if p.name == "dataset-2_walk_normal_001.bvh")
    loop = LiveLoop(PlaybackSource(read_bvh(take), BANDAI))
    frames = [loop.step(Control(stick=(0.0, 0.0 if f < 30 else 0.5), heading=0.0 if f < 120 else 1.0))
              for f in range(210)]
    assert not any(f.fallen for f in frames)
    late = np.mean([f.measured_velocity for f in frames[60:120]], axis=0)
    ref = np.mean([f.reference_velocity for f in frames[60:120]], axis=0)
    # heading 0: MuJoCo -Y; the playback reaches the command's 0.6 m/s with a step's overshoot (measured: the
    # reference 0.70 m/s, the simulation 0.71; 0.66 before the damping cap and the heavier legs)
    assert ref[1] == pytest.approx(-0.6, abs=0.15) and late[1] == pytest.approx(ref[1], abs=0.06)
    assert abs(late[0]) < 0.1
    turned = np.mean([f.measured_velocity for f in frames[-30:]], axis=0)
    cmd = frames[-1].commanded_velocity
    assert turned[:2] @ cmd[:2] / (cmd[:2] @ cmd[:2]) == pytest.approx(1.0, abs=0.2)  # turned 57 degrees with it


def _stance_slide(src, controls):
    """Per-frame horizontal motion (m) of the lowest contact joint of each source pose."""
    from artimo.motion import forward_kinematics

    feet = [src.skeleton.index(n) for n in src.profile.contact_joints]
    pts = []
    for c in controls:
        rot, tr = src.step(c)
        _, p = forward_kinematics(src.skeleton, rot[None], tr[None])
        pts.append(p[0, feet])
    pts = np.array(pts)
    low = np.argmin(pts[..., 1], axis=1)  # the stance joint (lowest) of each frame
    k = np.arange(1, len(pts))
    same = low[1:] == low[:-1]
    return np.linalg.norm(pts[k, low[1:]][:, [0, 2]] - pts[k - 1, low[1:]][:, [0, 2]], axis=-1)[same]


@pytest.mark.data
def test_real_walk_playback_keeps_stance_feet_planted(bandai_files):
    take = next(p for p in bandai_files if p.name == "dataset-2_walk_normal_001.bvh")
    src = PlaybackSource(read_bvh(take), BANDAI)
    src.reset()
    controls = [Control(stick=(0.0, 1.0 if f < 90 else 0.6), heading=0.0 if f < 60 else 0.8) for f in range(150)]
    slide = _stance_slide(src, controls)
    assert np.median(slide) < 0.003 and np.percentile(slide, 90) < 0.01  # m/frame (the old source: ~17 mm)
    assert abs(math.remainder(src.yaw - 0.8, 2 * math.pi)) < 0.1  # still steered to the heading


@pytest.mark.data
def test_op3_walks_a_real_take_five_seconds_without_falling(bandai_files):
    take = next(p for p in bandai_files if p.name == "dataset-2_walk_normal_001.bvh")
    loop = LiveLoop(PlaybackSource(read_bvh(take), BANDAI), LiveConfig(robot="op3"))
    frames = [loop.step(Control(stick=(0.0, 0.0 if f < 15 else 1.0))) for f in range(150)]
    assert not any(f.fallen for f in frames), [f.frame for f in frames if f.fallen][:1]
    cmd = frames[-1].commanded_velocity[:2]
    sim = np.mean([f.measured_velocity[:2] for f in frames[45:]], axis=0)
    cos = sim @ cmd / (np.linalg.norm(sim) * np.linalg.norm(cmd))
    assert cos > math.cos(math.radians(30.0)) and np.linalg.norm(sim) > 0.3 * np.linalg.norm(cmd), (sim, cmd)
    # a stop: the clip finishes its step and holds a double-support frame; the robot stands still
    stop = [loop.step(Control()) for _ in range(60)]
    assert not any(f.fallen for f in stop) and loop.source.rate == 0.0
    assert np.linalg.norm(np.mean([f.measured_velocity[:2] for f in stop[-20:]], axis=0)) < 0.05


@pytest.mark.data
def test_live_run_playback_stays_up_and_stands_on_the_floor(bandai_files):
    # LIVE_TRACK drives the root through the floor; the streaming support-and-balance tracking before it
    # is the same-run baseline (measured: 0.30 bw of assist standing and a fall in the run, against
    # 0.0001 bw and no fall)
    from artimo.sim.tracking.config import TrackConfig

    take = next(p for p in bandai_files if p.name == "dataset-2_run_normal_003.bvh")
    motion = read_bvh(take)
    controls = [Control() if f < 60 else Control(stick=(0.0, 1.0), run=True) for f in range(60 + motion.num_frames)]

    def play(cfg: LiveConfig) -> tuple[bool, float]:
        loop = LiveLoop(PlaybackSource(motion, BANDAI), cfg)
        frames = [loop.step(c) for c in controls]
        return any(f.fallen for f in frames), float(np.mean([f.assist_bw for f in frames[15:60]]))

    fell, standing = play(LiveConfig())
    # the baseline on the humanoid of its time (no damping cap, light legs: on today's it stays up too)
    from artimo.sim.humanoid.model import HumanoidConfig

    light = HumanoidConfig(leg_armature=None, damping_ratio_cap=None)
    fell_old, standing_old = play(LiveConfig(track=TrackConfig(), humanoid=light))
    assert not fell and fell_old
    assert standing < 0.1 and standing < 0.3 * standing_old  # the floor carries the standing body


def test_live_tracker_steps_with_the_contact_solve_corrections_it_is_given(walk):
    """LIVE_TRACK leaves both corrections off (measured: falls on the harsh script); given them, the live
    tracker simulates the solver-damping copy of the model and the playback still stands and walks."""
    import dataclasses

    from artimo.sim.tracking.presets import LIVE_TRACK

    assert not LIVE_TRACK.contact_velocity_product and not LIVE_TRACK.solver_damping
    track = dataclasses.replace(LIVE_TRACK, contact_velocity_product=True, solver_damping=True)
    loop = LiveLoop(PlaybackSource(walk, BANDAI), LiveConfig(track=track))
    assert loop.tracker.model.actuator_biasprm[:, 2].max() == 0.0  # the copy: the damping moved into the armature
    assert loop.humanoid.model.actuator_biasprm[:, 2].min() < 0.0  # the loop's own model keeps its kv
    frames = [loop.step(Control(stick=(0.0, 1.0))) for _ in range(60)]
    assert not any(f.fallen for f in frames[20:])
    assert np.mean([f.measured_velocity[1] for f in frames[-20:]]) < -0.6  # walking towards -Y


def _shipped_loop():
    from artimo.policy.runtime.generate import GenerateConfig, default_checkpoint, load_controller
    from artimo.sim.live.loop import ControllerSource

    if not default_checkpoint().exists():
        pytest.fail(f"the shipped model is missing at {default_checkpoint()}")
    return LiveLoop(ControllerSource(load_controller(GenerateConfig())))


def _knock_over(loop):
    d = loop.tracker.data
    d.qpos[3:7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]  # lying on its back
    d.qpos[2], d.qvel[:] = 0.25, 0.0


def _blow_up(loop):
    loop.tracker.data.qvel[:] = 1e6


@pytest.mark.slow
@pytest.mark.parametrize("upset", [_blow_up, _knock_over], ids=["diverged", "knocked-over"])
def test_a_reset_mid_run_stands_the_body_at_rest_and_the_next_10_s_never_diverge(upset):
    # issue 20: a reset (a fall, a divergence) put the body on the pose it had in flight, running; in
    # the viewer it blew up again 0.4-0.7 s after each reset, a cascade a player could not leave. Now
    # the loop resets like End: the generator back to its standing start, the body settled on it.
    loop = _shipped_loop()
    start = loop.data.qpos.copy()
    run = Control(stick=(0.0, 1.0), run=True)
    for _ in range(60):  # 2 s: running at full stick
        loop.step(run)
    upset(loop)
    frames = [loop.step(run) for _ in range(150)]  # within 5 s the loop has reset
    resets = [f for f in frames if f.reset]
    assert len(resets) == 1, [(f.frame, f.reset) for f in resets]
    assert resets[0].reset in ("diverged", "fall") and resets[0].resets == 1
    assert not any(f.diverged for f in frames[frames.index(resets[0]) + 1:])
    later = [loop.step(run) for _ in range(300)]  # the next 10 s, still running at full stick
    # the requirement: the 10 s after a reset never diverge (measured here: no fall either, but a
    # fall at full run is the live tracking's weakness, issue 20, and may differ on another CPU)
    assert not any(f.diverged for f in later), [f.frame for f in later if f.diverged]
    assert not any(f.reset == "diverged" for f in later)
    loop.reset()  # End: the same standing start as the first (settled, at rest)
    np.testing.assert_allclose(loop.data.qpos, start, atol=1e-9)
    assert float(np.abs(loop.data.qvel).max()) < 0.05  # settled: at rest, not in flight


def test_the_live_reference_is_grounded_on_the_sources_standing_start(walk):
    import dataclasses

    from artimo.sim.humanoid.reference import body_summary

    raised = dataclasses.replace(walk, translations=walk.translations.copy())
    raised.translations[:, 1, 1] += 0.03  # the root 3 cm higher (metres): the feet float
    lows = {}
    for ground in (True, False):
        loop = LiveLoop(PlaybackSource(raised, BANDAI), LiveConfig(ground_start=ground))
        q = pose_to_qpos(loop.humanoid, *loop.start_pose, None)
        _, _, floating = body_summary(loop.humanoid, q[None])
        assert loop.lift == pytest.approx(-float(floating[0]) if ground else 0.0, abs=1e-9)
        _, _, low = body_summary(loop.humanoid, loop.tracker.reference[None])
        lows[ground] = float(low[0])
        # the streamed frames keep the shift: the next pose is moved by the same lift
        loop.step(Control())
        assert loop.tracker.newest[2] == pytest.approx(pose_to_qpos(loop.humanoid, *loop.last_pose, None)[2]
                                                       + loop.lift, abs=1e-9)
        if not ground:  # floating: left where it is (only a start in the floor is lifted)
            assert lows[False] == pytest.approx(float(floating[0]), abs=1e-9) and lows[False] > 0.004
    assert abs(lows[True]) < 1e-9
