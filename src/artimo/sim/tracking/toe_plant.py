"""Planted toes: while the reference's ball of the foot is on the floor, the toe segment is held flat.

In the capture, push-off rolls the foot over the tip of the toes: the toe joint (the ball of the foot)
rises 1-3 cm and moves 2-4 mm per frame while the heel comes up, and the simulated foot, tracking those
angles, rolls the same way and slides its toe joint (the toes skated 1.2x the reference's on the file
measure, ``docs/tuning.md#planted-toes``). Here the toe hinges get world-orientation targets
(:class:`~artimo.sim.tracking.ankle.AnkleController` on the toes) that are the reference's toe orientation
turned, by the smallest rotation, until the toe's sole box lies flat (its normal vertical), with a weight
1 while the reference's toe joint is within ``plant_height`` of its floor, falling linearly to 0 over
``fade`` above it: the toe box stays on the floor and the foot pivots about the toe joint, which stays
put until the toes lift off.
"""

from __future__ import annotations

import mujoco
import numpy as np

from artimo.sim.humanoid.model import Humanoid

__all__ = ["planted_toe_quats"]


def _toe_geoms(humanoid: Humanoid, bodies: list[int]) -> list[int]:
    """The sole box geom of each toe body."""
    model = humanoid.model
    out = []
    for b in bodies:
        gs = [g for g in humanoid.foot_geoms if int(model.geom_bodyid[g]) == b]
        if not gs:
            raise ValueError(f"toe body {b} has no sole box")
        out.append(gs[0])
    return out


def _rotate(q: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """World quaternion ``exp(rotvec) * q`` (wxyz)."""
    dq = np.zeros(4)
    mujoco.mju_axisAngle2Quat(dq, rotvec / max(np.linalg.norm(rotvec), 1e-12), float(np.linalg.norm(rotvec)))
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, dq, q)
    return out


def planted_toe_quats(humanoid: Humanoid, bodies: list[int], qpos: np.ndarray, plant_height: float = 0.025,
                      fade: float = 0.02, floor_percentile: float = 5.0) -> np.ndarray:
    """World quaternions (S, T, 4) wxyz for the toe bodies at the reference poses ``qpos`` (S, nq).

    Args:
        humanoid: the model (its sole boxes say which way is flat).
        bodies: the toe bodies' MuJoCo ids.
        plant_height: reference toe-joint height above its floor up to which the toe is held flat, m.
        fade: height over which the flattening fades out above ``plant_height``, m.
        floor_percentile: the toe joint's floor, a percentile of its reference heights (as the skating measure).
    """
    model = humanoid.model
    data = mujoco.MjData(model)
    geoms = _toe_geoms(humanoid, bodies)
    S, T = qpos.shape[0], len(bodies)
    quats = np.zeros((S, T, 4))
    normals = np.zeros((S, T, 3))
    heights = np.zeros((S, T))
    for s in range(S):
        data.qpos[:] = qpos[s]
        mujoco.mj_kinematics(model, data)
        quats[s] = data.xquat[bodies]
        heights[s] = data.xpos[bodies, 2]
        normals[s] = data.geom_xmat[geoms].reshape(T, 3, 3)[:, :, 2]  # the box's z axis: its sole normal
    h = heights - np.percentile(heights, floor_percentile, axis=0)
    w = np.clip((plant_height + fade - h) / max(fade, 1e-9), 0.0, 1.0)  # (S, T)
    up = np.array([0.0, 0.0, 1.0])
    out = quats.copy()
    for s in range(S):
        for t in range(T):
            if w[s, t] <= 0.0:
                continue
            n = normals[s, t] / np.linalg.norm(normals[s, t])
            axis = np.cross(n, up)
            sin, cos = np.linalg.norm(axis), float(n @ up)
            if sin < 1e-9:
                continue
            out[s, t] = _rotate(quats[s, t], axis / sin * np.arctan2(sin, cos) * w[s, t])
    return out
