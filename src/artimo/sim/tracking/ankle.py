"""Ankle strategy: track the feet's world orientation instead of their angle relative to the shin.

Position actuators track each hinge's reference angle relative to its parent. For the ankle this
means the sole follows the shin: when the simulated shin leans differently from the reference (the
body lags or leads by a few centimetres), a planted foot is tipped onto its heel or toe edge, rolls,
and its corners skate. :class:`AnkleController` gives the ankles (the first foot joint of each leg)
targets that put the foot body at the *reference's world orientation*: with ``R`` the simulated foot
rotation, ``R_ref`` the reference's and ``J_r`` (3, 3) the world axes of the ankle's hinges,
``q_target = q + J_r^+ log(R_ref R^T)`` (one Gauss-Newton step per control update, damped), so the
ankle PD becomes a PD on the foot's world orientation; the rest of the leg still tracks its angles.
The same controller on the toes (``joints=toe_joints(humanoid)``, ``TrackConfig.toe_world``) keeps the
toe segment at the reference's world orientation: flat on the floor while the ball of the foot is
planted, whatever the foot above it does, so push-off pivots about the toe joint.
"""

from __future__ import annotations

import mujoco
import numpy as np

from artimo.sim.humanoid.model import Humanoid
from artimo.sim.tracking.rotation_error import quat_error

__all__ = ["AnkleController", "ankle_joints", "toe_joints"]


def ankle_joints(humanoid: Humanoid) -> list[int]:
    """Skeleton indices of the first foot joint of each leg (the ankles) that have hinges."""
    feet = set(humanoid.feet)
    return [j for j in humanoid.feet if humanoid.skeleton.parents[j] not in feet and humanoid.hinge_dof[j]]


def toe_joints(humanoid: Humanoid) -> list[int]:
    """Skeleton indices of the foot joints after each leg's first (the toes) that have hinges."""
    return [j for j in humanoid.toes if humanoid.hinge_dof[j]]


class AnkleController:
    """World-orientation targets for the ankle hinges (see the module doc).

    Args:
        humanoid: the model.
        max_correction: cap on ``|q_target - q_ref|`` per hinge, rad (a bad pose never asks for a flip).
        damping: Tikhonov damping of the 3x3 solve (near gimbal lock), rad^2.
        joints: the joints it drives (default :func:`ankle_joints`).
    """

    def __init__(self, humanoid: Humanoid, max_correction: float = 0.6, damping: float = 1e-3,
                 joints: list[int] | None = None):
        self.humanoid = humanoid
        model = humanoid.model
        self.joints = ankle_joints(humanoid) if joints is None else list(joints)
        self.bodies = [int(humanoid.body_ids[j]) for j in self.joints]
        self.dofs = [np.array(humanoid.hinge_dof[j], dtype=int) for j in self.joints]
        self.qadr = [np.array(humanoid.hinge_qpos[j], dtype=int) for j in self.joints]
        act = {int(d): k for k, d in enumerate(humanoid.actuated_dof)}
        self.actuators = [np.array([act[int(d)] for d in dofs], dtype=int) for dofs in self.dofs]
        self.max_correction = float(max_correction)
        self.damping = float(damping)
        self._ref = mujoco.MjData(model)
        self._jac = np.zeros((3, model.nv))
        self._quat = np.zeros(4)

    def reference_quats(self, qpos: np.ndarray) -> np.ndarray:
        """World quaternions (S, A, 4) wxyz of the ankle bodies at reference poses ``qpos`` (S, nq)."""
        model = self.humanoid.model
        out = np.zeros((qpos.shape[0], len(self.bodies), 4))
        for s in range(qpos.shape[0]):
            self._ref.qpos[:] = qpos[s]
            mujoco.mj_kinematics(model, self._ref)
            out[s] = self._ref.xquat[self.bodies]
        return out

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, ctrl: np.ndarray, ref_quats: np.ndarray,
              ref_hinges: np.ndarray) -> None:
        """Overwrite the ankle entries of ``ctrl`` (nu,) in place.

        Args:
            data: the simulation (its kinematics from the last step are used).
            ref_quats: (A, 4) reference world quaternions of the ankle bodies.
            ref_hinges: (nq,) the reference qpos (for the correction cap).
        """
        for a, b in enumerate(self.bodies):
            err = quat_error(ref_quats[a], data.xquat[b])  # world rotation vector R_ref R^T
            mujoco.mj_jacBody(model, data, None, self._jac, b)
            J = self._jac[:, self.dofs[a]]
            dq = np.linalg.solve(J.T @ J + self.damping * np.eye(J.shape[1]), J.T @ err)
            q = data.qpos[self.qadr[a]] + dq
            qr = ref_hinges[self.qadr[a]]
            ctrl[self.actuators[a]] = np.clip(q, qr - self.max_correction, qr + self.max_correction)
