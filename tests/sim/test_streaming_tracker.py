"""The one tracker: a whole clip and the same clip streamed through a look-ahead window run one control law."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "policy"))
from _prepare_synth import walking_motion

from artimo.errors import SimulationError
from artimo.motion import BANDAI, forward_kinematics
from artimo.sim.humanoid.model import build_humanoid
from artimo.sim.humanoid.reference import build_reference, interpolate, reference_derivatives
from artimo.sim.tracking.control_law import control_targets
from artimo.sim.tracking.presets import LIVE_TRACK, RECORD_TRACK
from artimo.sim.tracking.reference_window import ReferenceWindow
from artimo.sim.tracking.streaming import StreamingTracker
from artimo.sim.tracking.tracker import track


@pytest.fixture(scope="module")
def walk_ref():
    motion = walking_motion(seconds=1.5, swing_deg=20.0)
    R, p = forward_kinematics(motion.skeleton, motion.rotations[:1], motion.translations[:1])
    h = build_humanoid(motion.skeleton, root=BANDAI.root, feet=BANDAI.contact_joints, stand_pose=(R[0], p[0]),
                       hinge_order=BANDAI.hinge_order, profile=BANDAI)
    return h, build_reference(h, motion)


def _stream(h, ref, config, lookahead: int, past: int = 10) -> tuple[np.ndarray, StreamingTracker]:
    """The clip pushed frame by frame, the source ``lookahead`` frames ahead; (F, nq) the body's states."""
    t = StreamingTracker(h, config, ref.fps, lookahead=lookahead, past=past)
    t.start(ref.qpos[0], ref.qvel[0])  # the clip starts in mid-stride
    t.window.clear(0)  # the source starts ahead: the window holds the clip's first lookahead + 1 frames
    for f in range(lookahead + 1):
        t.push(ref.qpos[f])
    out = [t.data.qpos.copy()]
    for f in range(1, ref.num_frames - lookahead):
        t.push(ref.qpos[f + lookahead])
        assert not t.advance().diverged
        out.append(t.data.qpos.copy())
    return np.array(out), t


def test_the_window_has_the_whole_clips_derivatives_inside_it(walk_ref) -> None:
    h, ref = walk_ref
    w = ReferenceWindow(h.model, ref.fps, past=5)
    for q in ref.qpos[:20]:
        w.push(q)
    w.drop_before(12)  # keeps frames 7..19
    assert (w.first, w.last) == (7, 19)
    win = w.reference()
    np.testing.assert_array_equal(win.qpos, ref.qpos[7:20])
    # central differences: equal to the clip's away from the window's two ends
    qvel, _ = reference_derivatives(h.model, ref.qpos, ref.fps)
    np.testing.assert_allclose(win.qvel[1:-1], qvel[8:19], atol=1e-12)
    np.testing.assert_allclose(win.qacc[2:-2], ref.qacc[9:18], atol=1e-9)


def test_streamed_targets_equal_the_whole_clips_where_the_window_reaches(walk_ref) -> None:
    h, ref = walk_ref
    w = ReferenceWindow(h.model, ref.fps, past=12)
    for q in ref.qpos[:30]:
        w.push(q)
    w.drop_before(15)
    dt = float(h.model.opt.timestep)
    t_clip = 15 / ref.fps + (np.arange(16) + 1) * dt  # frame 15 -> 16 of the clip
    whole = control_targets(h, ref, RECORD_TRACK, t_clip)
    streamed = control_targets(h, w.reference(), RECORD_TRACK, t_clip - w.first / ref.fps)
    np.testing.assert_allclose(streamed.q, whole.q, atol=1e-9)
    np.testing.assert_allclose(streamed.ctrl, whole.ctrl, atol=1e-9)  # the 15 ms lead reads the window
    # the smoothed root acceleration (sigma 2 frames) differs only by the kernel's far tails
    np.testing.assert_allclose(streamed.floor_acc, whole.floor_acc, atol=1e-3 * np.abs(whole.floor_acc).max())


def test_a_streamed_clip_tracks_as_the_whole_clip_does(walk_ref) -> None:
    h, ref = walk_ref
    whole = track(h, ref, LIVE_TRACK).qpos
    K = 12
    streamed, t = _stream(h, ref, LIVE_TRACK, lookahead=K, past=12)
    F = len(streamed)
    # the same law on the same targets (the window reaches past the smoothing kernel): the same motion over
    # 1.1 s of walking, but for rounding (the instants' times are summed differently)
    np.testing.assert_allclose(streamed, whole[:F], atol=1e-7)
    # with no look-ahead the hinges' lead and the smoothing stop at the newest frame: another motion
    blind, _ = _stream(h, ref, LIVE_TRACK, lookahead=0)
    assert np.abs(blind[:F, :3] - whole[:F, :3]).max() > 1e-4
    assert t.frame == F - 1 and t.window.last == t.frame + K


def test_the_body_answers_the_source_lookahead_frames_later(walk_ref) -> None:
    h, ref = walk_ref
    q0 = ref.qpos[0].copy()
    for K in (0, 3):
        t = StreamingTracker(h, LIVE_TRACK, ref.fps, lookahead=K)
        t.start(q0)
        bent = t.data.qpos.copy()
        bent[7 + 2] += 0.3  # one hinge asked to bend
        ctrl = []
        for _ in range(6):
            t.push(bent)
            t.advance()
            ctrl.append(float(t.data.ctrl[2]))
        # the hinge's PD target stays on the standing pose for K frames, then moves
        start = float(q0[7 + 2])
        moved = [abs(c - start) > 1e-6 for c in ctrl]
        assert moved.index(True) == K, ctrl
        np.testing.assert_allclose(t.reference, bent, atol=1e-9)


def test_advancing_past_the_reference_is_refused(walk_ref) -> None:
    h, ref = walk_ref
    t = StreamingTracker(h, LIVE_TRACK, ref.fps, lookahead=2)
    t.start(ref.qpos[0])  # the window: the start pose for frames 0..2; frame 1 needs frame 3 too
    with pytest.raises(SimulationError, match="frame 1 is not in the reference yet"):
        t.advance()
    t.push(ref.qpos[0])
    t.advance()
    assert t.frame == 1
    with pytest.raises(SimulationError, match="lookahead must be 0 or more"):
        StreamingTracker(h, LIVE_TRACK, ref.fps, lookahead=-1)


def test_the_whole_clip_interpolates_the_reference_at_every_physics_step(walk_ref) -> None:
    h, ref = walk_ref
    t = StreamingTracker(h, RECORD_TRACK, ref.fps)
    t.load(ref)
    t.start(ref.qpos[0], ref.qvel[0])
    for _ in range(5):
        t.advance()
    q, v = interpolate(ref, np.array([5 / ref.fps]))
    np.testing.assert_allclose(t.reference, q[0], atol=1e-9)
    np.testing.assert_allclose(t.reference_velocity, v[0], atol=1e-9)
    assert t.step_count == 5 * t.substeps and t.ready
