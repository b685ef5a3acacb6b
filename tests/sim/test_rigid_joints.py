"""Zero-offset joints a clip never rotates get no hinges: CMU's hip bones, collars and hands (issue #21 part 2).

The CMU database's skeleton gives ``LHipJoint``/``RHipJoint`` no degree of freedom and its 3ds Max BVH
release leaves the collars and hands at constant angles; built with three actuated hinges each they
split the pelvis into three sprung bodies (docs/tuning.md#cmu-rigid-joints).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from artimo.errors import SimulationError
from artimo.motion import CMU, Motion, detect_profile, forward_kinematics, read_bvh
from artimo.motion.rotations import quat_from_euler
from artimo.sim.humanoid.model import build_humanoid
from artimo.sim.humanoid.reference import motion_to_qpos, qpos_to_local
from artimo.sim.humanoid.skeleton_layout import still_joints
from artimo.sim.recording.recorder import RecordConfig, _build_body
from motion_factory import cmu_skeleton

STILL = ("LHipJoint", "RHipJoint", "LeftCollar", "RightCollar", "lhand", "rhand")
#: constant in the shared take too, but with bones of their own: kept
FINGERS = ("LFingers", "RFingers")


def _cmu_clip(frames: int = 6, seed: int = 0) -> Motion:
    """A CMU-like clip: every joint turns by a few degrees per frame except :data:`STILL` and :data:`FINGERS`
    (each held at its own constant angle) and the root, which only translates."""
    sk = cmu_skeleton()
    rng = np.random.default_rng(seed)
    eul = rng.uniform(-0.3, 0.3, size=(frames, sk.num_joints, 3))
    for n in STILL + FINGERS:
        eul[:, sk.index(n)] = rng.uniform(-0.3, 0.3, size=3)  # constant, not zero
    eul[:, 0] = 0.0
    rot = quat_from_euler(eul, "ZYX")
    tr = np.broadcast_to(sk.offsets, (frames, sk.num_joints, 3)).copy()
    tr[:, 0, 2] = np.linspace(0.0, 0.1, frames)
    return Motion(sk, rot, tr, fps=30.0)


def test_still_joints_are_the_constant_zero_offset_ones_below_the_root() -> None:
    m = _cmu_clip()
    # the root never turns either, but it carries the free joint; the fingers have bones: not listed
    assert set(still_joints(m.skeleton, m.rotations)) == set(STILL)
    # a clip that stands still welds every zero-offset joint, and none with a bone of its own
    frozen = np.broadcast_to(m.rotations[:1], m.rotations.shape)
    assert set(still_joints(m.skeleton, frozen)) == set(STILL) | {"lowerback", "lowerneck", "LThumb", "RThumb"}
    # a turn of 0.01 rad on one frame is motion at the default tolerance (1e-3 rad), still at 0.02
    rot = m.rotations.copy()
    j = m.skeleton.index("lhand")
    rot[3, j] = quat_from_euler(np.array([[[0.0, 0.0, 0.01]]]), "ZYX")[0, 0]
    rot[:3, j] = rot[4:, j] = quat_from_euler(np.zeros((1, 1, 3)), "ZYX")[0, 0]
    assert "lhand" not in still_joints(m.skeleton, rot)
    assert "lhand" in still_joints(m.skeleton, rot, tolerance=0.02)
    # q and -q are one rotation
    rot[:, j] = quat_from_euler(np.zeros((1, 1, 3)), "ZYX")[0, 0]
    rot[::2, j] *= -1.0
    assert "lhand" in still_joints(m.skeleton, rot)
    with pytest.raises(SimulationError, match=r"still_joints: expected rotations of shape \(F >= 1, 31, 4\)"):
        still_joints(m.skeleton, m.rotations[:, :5])


def test_rigid_joints_have_no_hinges_and_keep_their_rotation_through_the_humanoid() -> None:
    m = _cmu_clip()
    R, p = forward_kinematics(m.skeleton, m.rotations, m.translations)
    full = build_humanoid(m.skeleton, stand_pose=(R[0], p[0]), profile=CMU)
    rigid = build_humanoid(m.skeleton, stand_pose=(R[0], p[0]), profile=CMU, rigid=STILL)
    assert full.model.nu - rigid.model.nu == 3 * len(STILL)
    assert rigid.model.nbody == full.model.nbody  # the bodies stay, welded to their parents
    assert rigid.mass == pytest.approx(full.mass)
    for n in STILL:
        j = m.skeleton.index(n)
        assert rigid.hinge_qpos[j] == () and len(full.hinge_qpos[j]) == 3
        assert mujoco.mj_name2id(rigid.model, mujoco.mjtObj.mjOBJ_JOINT, f"{n}_x") == -1
    # the reference skips them; the filtered motion keeps the template's (the clip's constant) rotation,
    # and every other joint round-trips through its hinges
    qpos = motion_to_qpos(rigid, m.rotations, m.translations)
    template = np.broadcast_to(np.array([1.0, 0, 0, 0]), m.rotations.shape).copy()
    for n in STILL:
        template[:, m.skeleton.index(n)] = m.rotations[:, m.skeleton.index(n)]
    rot, _ = qpos_to_local(rigid, qpos, template, m.translations)
    dots = np.abs(np.sum(rot * m.rotations, axis=-1))
    assert np.all(dots > 1.0 - 1e-9)
    # the model's welded bodies sit where the skeleton's joints are, frame by frame
    data = mujoco.MjData(rigid.model)
    data.qpos[:] = qpos[4]
    mujoco.mj_kinematics(rigid.model, data)
    for n in ("LeftHip", "LeftShoulder", "LFingers"):
        jp = p[4, m.skeleton.index(n)]
        assert np.allclose(data.xpos[rigid.body_ids[m.skeleton.index(n)]], [jp[0], -jp[2], jp[1]], atol=1e-9)


def test_rigid_joints_must_exist_and_cannot_be_the_root() -> None:
    sk = cmu_skeleton()
    with pytest.raises(SimulationError, match=r"rigid joints \['LeftPinky'\] are not in the skeleton"):
        build_humanoid(sk, profile=CMU, rigid=("LHipJoint", "LeftPinky"))
    with pytest.raises(SimulationError, match="root joint 'Hips' carries the free joint and cannot be rigid"):
        build_humanoid(sk, profile=CMU, rigid=("Hips",))


def test_the_recorder_welds_the_still_joints_unless_told_not_to() -> None:
    m = _cmu_clip(frames=12)
    h = _build_body(m, RecordConfig(video=False, fit_soles=False), CMU)
    assert {m.skeleton.names[j] for j in range(m.skeleton.num_joints) if not h.hinge_qpos[j]} == {"Hips", *STILL}
    h = _build_body(m, RecordConfig(video=False, fit_soles=False, still_joint_tolerance=None), CMU)
    assert all(h.hinge_qpos[j] for j in range(1, m.skeleton.num_joints))


@pytest.mark.data
def test_real_cmu_take_welds_six_joints_and_bandai_none(cmu_dir, bandai_files) -> None:
    """The shared CMU take holds :data:`STILL` (and the fingers) constant over its 1247 frames; Bandai
    takes have no zero-offset joint below the hips (their ``joint_Root`` above them is not simulated),
    so their bodies are built as before."""
    m = read_bvh(cmu_dir / "131_02.bvh")
    assert detect_profile(m.skeleton).name == "cmu"
    assert set(still_joints(m.skeleton, m.rotations)) == set(STILL)
    assert set(still_joints(m.skeleton, m.rotations, tolerance=np.pi)) == set(STILL) | {"lowerback", "lowerneck",
                                                                                          "LThumb", "RThumb"}
    for path in bandai_files[::40]:
        b = read_bvh(path)
        assert still_joints(b.skeleton, b.rotations) == (), path.name
