"""Planted toes: the toe targets lie the toe's sole box flat while the reference's toe is on the floor."""

from __future__ import annotations

import mujoco
import numpy as np
from sim_factory import TINY_FEET, random_pose_motion, tiny_skeleton

from artimo.sim.humanoid.model import build_humanoid
from artimo.sim.humanoid.reference import build_reference
from artimo.sim.tracking.ankle import AnkleController, toe_joints
from artimo.sim.tracking.toe_plant import planted_toe_quats


def _sole_normals(hum, bodies, quats) -> np.ndarray:
    """World normals (S, T, 3) of the toe boxes if the toe bodies had world orientations ``quats``."""
    model = hum.model
    out = np.zeros(quats.shape[:2] + (3,))
    for t, b in enumerate(bodies):
        g = next(g for g in hum.foot_geoms if int(model.geom_bodyid[g]) == b)
        local = np.zeros(9)
        mujoco.mju_quat2Mat(local, model.geom_quat[g])
        for s in range(quats.shape[0]):
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, quats[s, t])
            out[s, t] = (R.reshape(3, 3) @ local.reshape(3, 3))[:, 2]
    return out


def test_planted_toes_are_flat_and_lifted_toes_keep_the_reference() -> None:
    hum = build_humanoid(tiny_skeleton(), feet=TINY_FEET)
    ref = build_reference(hum, random_pose_motion(hum.skeleton, frames=2, seed=2, spread=0.5))
    ctl = AnkleController(hum, joints=toe_joints(hum))
    assert [hum.skeleton.names[j] for j in ctl.joints] == [f for f in TINY_FEET if "Toe" in f]
    q = np.repeat(ref.qpos[:1], 6, axis=0)  # one random pose: frames 0-2 are the toes' floor
    q[3:, 2] += 0.2  # frames 3-5: the whole body 20 cm up, the toes far above their floor
    own = ctl.reference_quats(q)
    flat = planted_toe_quats(hum, ctl.bodies, q, plant_height=0.025, fade=0.02)
    n_own = _sole_normals(hum, ctl.bodies, own)
    n_flat = _sole_normals(hum, ctl.bodies, flat)
    # the random poses tilt the toes; the planted frames' toe boxes lie flat, the lifted ones are unchanged
    tilt = np.degrees(np.arccos(np.clip(n_own[..., 2], -1, 1)))
    assert tilt[:3].max() > 5.0
    np.testing.assert_allclose(n_flat[:3, :, 2], 1.0, atol=1e-9)
    np.testing.assert_allclose(flat[3:], own[3:], atol=1e-12)
    # the smallest rotation: the toe keeps its heading (the horizontal part of its forward axis)
    for s in range(3):
        for t in range(len(ctl.bodies)):
            Ro, Rf = np.zeros(9), np.zeros(9)
            mujoco.mju_quat2Mat(Ro, own[s, t])
            mujoco.mju_quat2Mat(Rf, flat[s, t])
            axis = np.cross(n_own[s, t], [0.0, 0.0, 1.0])
            if np.linalg.norm(axis) > 1e-6:  # the rotation axis is horizontal and normal to the old normal
                rot = Rf.reshape(3, 3) @ Ro.reshape(3, 3).T
                vec = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
                assert abs(vec[2]) < 1e-9
