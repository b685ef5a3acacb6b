"""Root tracking through the floor: contact forces in friction cones at the sole corners, the rest is the assist.

The tracker wants the root (pelvis) to accelerate as ``a_des = a_ref + PD(root error)``; from the
root rows of the equations of motion that takes the generalized force ``b = M_r a + h_r`` on the root
(``M_r`` the root rows of the mass matrix, the hinges' accelerations taken as zero, ``h`` gravity and
Coriolis forces). The floor can supply only forces at the corners of the soles that touch it, each
inside its friction cone (a pyramid of ``edges`` directions, ``lambda >= 0``):

    min_lambda  || A lambda - b ||^2 + eps || lambda ||^2,   lambda >= 0,   A = sum_c J_c,root^T D_c

(a non-negative least-squares problem, :func:`scipy.optimize.nnls`). With the forces ``f_c = D_c
lambda_c`` the hinges get the feed-forward ``h_j - sum_c J_c,j^T f_c`` (the stance legs push the body
along ``a_des``) and the root keeps the residual ``b - A lambda``: the part of the motion the floor
cannot produce, which is what the external assist supplies, capped. Because every corner force
has a non-negative normal part and stays in its cone, this part of the feed-forward never asks a
planted foot for a torque that tips it onto an edge (the centre of pressure stays inside the corners
in contact) or for a push that makes it slide. The residual *torque* can go through the stance legs
as before (``torque_legs``, between the root and the soles: that part can tip a foot) instead of the
assist's small torque cap; without it most clips fall.
"""

from __future__ import annotations

import operator

import mujoco
import numpy as np

from artimo.sim.constants import FREE_DOFS
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.tracking.balance import _capped, _quat2mat, _quat_error, support_forces
from artimo.sim.tracking.config import ContactForceConfig
from artimo.sim.tracking.corner_forces import ContactForces, sum_arrays

__all__ = ["ContactForces", "RootThroughFloor"]  # ContactForces: the corner solve, from corner_forces


class RootThroughFloor:
    """The tracker's root control through the floor (see the module doc), one call per control update.

    Args:
        humanoid: the model.
        config: the distribution's settings.
        kp, kd: (3,) position gains on the root's position error, s^-2 and s^-1 (x, y, z).
        kp_rot, kd_rot: orientation gains, s^-2 and s^-1.
        torque_cap: cap on the residual torque produced through the stance legs, N m.
        toe_scale: factor on the toe hinges' feed-forward.
        free_fall: in flight, the hinges' feed-forward keeps their accelerations at zero with the root free.
    """

    def __init__(self, humanoid: Humanoid, config: ContactForceConfig, *, kp: np.ndarray, kd: np.ndarray,
                 kp_rot: float, kd_rot: float,
                 torque_cap: float, toe_scale: float = 1.0, free_fall: bool = False):
        model = humanoid.model
        self.h = humanoid
        self.config = config
        mu = float(model.geom_friction[humanoid.foot_geoms[0], 0]) if humanoid.foot_geoms else 1.0
        self.forces = ContactForces(humanoid, mu, config)
        #: (S, 6) the reference part of the desired root acceleration at each control instant of a block (set by
        #: :class:`~artimo.sim.tracking.control_law.ControlLaw` per block; ``control``'s ``step`` indexes it)
        self.root_acc = np.zeros((1, FREE_DOFS))
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        self.kp_rot, self.kd_rot = float(kp_rot), float(kd_rot)
        self.torque_cap = float(torque_cap)
        self.toe_scale = float(toe_scale)
        self.free_fall = bool(free_fall)
        self.floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.feet = {int(g) for g in humanoid.foot_geoms}
        self.root_body = int(humanoid.body_ids[humanoid.root])
        self._jac = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._Ma = np.zeros(model.nv)
        self._Rr = np.empty(9)
        self._w, self._w_ref = np.empty(3), np.empty(3)
        self._qacc = np.zeros(model.nv)
        self._held: tuple[np.ndarray, list[float], bool] | None = None
        self._calls = 0
        # per-call invariants and buffers: the gains as floats, whether the root body moves by its free
        # joint alone (its rotational Jacobian is then zero on every hinge), the soles' summed J_r of the
        # last solve, a 3-vector
        self._kp3, self._kd3 = [float(v) for v in self.kp], [float(v) for v in self.kd]
        self._root_free = bool(model.body_dofnum[self.root_body] == FREE_DOFS
                               and model.body_parentid[self.root_body] == 0)
        self._legs_jr: np.ndarray | None = None
        self._rt = np.zeros(3)

    def desired_root_acc(self, data: mujoco.MjData, step: int, q_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
        """(6,) the root acceleration to aim at (free-joint coordinates): reference plus PD on the root error."""
        return np.array(self._desired(data, step, q_ref, v_ref))

    def _desired(self, data: mujoco.MjData, step: int, q_ref: np.ndarray, v_ref: np.ndarray) -> list[float]:
        """:meth:`desired_root_acc` as 6 Python floats: the 3-vectors and 3 x 3 rotations of a control
        update in floats, with MuJoCo's operations in its order (``mju_quat2Mat``, ``mju_mulMatVec3``,
        ``mju_mulMatTVec3``, the rotation error), so the same bits as in numpy and MuJoCo, without a
        microsecond of call overhead per 3-vector (``docs/tuning.md#physics-speed``)."""
        R = data.xmat[self.root_body].tolist()  # (9,) row-major
        qp, qv = data.qpos[0:7].tolist(), data.qvel[0:6].tolist()
        qr, vr = q_ref[0:7].tolist(), v_ref[0:6].tolist()
        ra = self.root_acc[step].tolist()
        (p0, p1, p2), (d0, d1, d2) = self._kp3, self._kd3  # unrolled: no comprehension's call a step
        out = [ra[0] + (p0 * (qr[0] - qp[0]) + d0 * (vr[0] - qv[0])),
               ra[1] + (p1 * (qr[1] - qp[1]) + d1 * (vr[1] - qv[1])),
               ra[2] + (p2 * (qr[2] - qp[2]) + d2 * (vr[2] - qv[2]))]
        Rr = _quat2mat(qr[3], qr[4], qr[5], qr[6])
        v0, v1, v2 = qv[3], qv[4], qv[5]  # the body-frame angular velocity, to world: R v
        w = (R[0] * v0 + R[1] * v1 + R[2] * v2, R[3] * v0 + R[4] * v1 + R[5] * v2, R[6] * v0 + R[7] * v1 + R[8] * v2)
        v0, v1, v2 = vr[3], vr[4], vr[5]
        wr = (Rr[0] * v0 + Rr[1] * v1 + Rr[2] * v2, Rr[3] * v0 + Rr[4] * v1 + Rr[5] * v2,
              Rr[6] * v0 + Rr[7] * v1 + Rr[8] * v2)
        e0, e1, e2 = _quat_error(qr[3:7], qp[3:7])
        kdr, kpr = self.kd_rot, self.kp_rot
        u0 = (wr[0] - w[0]) * kdr + kpr * e0  # kp e + kd (w_ref - w), world
        u1 = (wr[1] - w[1]) * kdr + kpr * e1
        u2 = (wr[2] - w[2]) * kdr + kpr * e2
        out.append(ra[3] + (R[0] * u0 + R[3] * u1 + R[6] * u2))  # R^T (...): the body frame
        out.append(ra[4] + (R[1] * u0 + R[4] * u1 + R[7] * u2))
        out.append(ra[5] + (R[2] * u0 + R[5] * u1 + R[8] * u2))
        return out

    def _touching(self, data: mujoco.MjData) -> set[int]:
        """The sole geoms in contact with the floor."""
        if data.ncon == 0:
            return set()
        con = data.contact
        floor, feet = self.floor, self.feet
        g1, g2 = con.geom1.tolist(), con.geom2.tolist()
        if g1.count(floor) == len(g1):  # the usual case, the floor first in every pair: one set operation
            return feet.intersection(g2)
        return {b if a == floor else a for a, b in zip(g1, g2, strict=True)
                if (a == floor and b in feet) or (b == floor and a in feet)}

    def control(self, model: mujoco.MjModel, data: mujoco.MjData, step: int, q_ref: np.ndarray,
                v_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hinge feed-forward ``tau`` (nv,) and the root residual (6,) (N, N m in the free joint's
        coordinates: world force, body-frame torque) that the assist may supply."""
        ra = self._desired(data, step, q_ref, v_ref)
        k = max(1, int(self.config.decimation))
        b = None
        if self._held is None or self._calls % k == 0:
            touching = self._touching(data)
            if touching:
                tau0, floor_resid = self.forces.solve(model, data, ra, touching)
                b = self.forces.last_b.tolist()  # the root's demand of this state: no second mj_mulM
                floor_force = (self.forces.last_b - floor_resid).tolist()  # the corners' generalized root force
                self._legs_jr = self._sole_rotation_sum()
            else:
                tau0 = support_forces(model, data, self.h, self._jac, self._jacr, self.h.weight, None, 1.0,
                                      free_fall=self.free_fall)
                floor_force = [0.0] * FREE_DOFS
            self._held = (tau0, floor_force, bool(touching))
        self._calls += 1
        tau0, floor_force, in_contact = self._held
        # between solves the corner forces are held; the root's demand is recomputed every update
        if b is None:
            self._qacc[:FREE_DOFS] = ra
            mujoco.mj_mulM(model, data, self._Ma, self._qacc)
            b = list(map(operator.add, self._Ma[:FREE_DOFS].tolist(), data.qfrc_bias[:FREE_DOFS].tolist()))
        resid = list(map(operator.sub, b, floor_force))
        if self.config.no_lift_above and data.qpos[2] > q_ref[2] and resid[2] > 0:
            resid[2] = 0.0  # a body above its reference is not held up
        if in_contact and self.config.torque_legs > 0:
            tau = self._torque_legs(model, data, tau0, resid)
        else:
            tau = tau0.copy()
        if self.toe_scale != 1.0:
            tau[self.h.toe_dofs] *= self.toe_scale
        tau[:FREE_DOFS] = 0.0
        return tau, np.array(resid)

    def _sole_rotation_sum(self) -> np.ndarray | None:
        """The last solve's soles' rotational Jacobians summed (3, nv), for :meth:`_torque_legs`; None where
        the root body's own rotational Jacobian is not only its free joint's (then the general product)."""
        jacs = self.forces.geom_jacs
        if not self._root_free or not jacs:
            return None
        return sum_arrays([jr for _, _, jr in jacs])

    def _torque_legs(self, model: mujoco.MjModel, data: mujoco.MjData, tau0: np.ndarray, resid: list[float]
                     ) -> np.ndarray:
        """``tau0`` plus the share of the residual torque that goes between the root and the soles through
        the stance legs (capped; the root entries are left for the caller to zero); ``resid``'s torque loses
        it (in place)."""
        R = data.xmat[self.root_body].reshape(3, 3)
        self._rt[:] = resid[3:6]
        k = self.config.torque_legs  # k (R r) and t / m in floats: numpy's elementwise products, the same bits
        t0, t1, t2 = (R @ self._rt).tolist()
        t = _capped(k * t0, k * t1, k * t2, self.torque_cap)
        jacs = self.forces.geom_jacs
        m = len(jacs)
        u = np.array([t[0] / m, t[1] / m, t[2] / m])
        if self._legs_jr is not None:
            # sum over the soles of (J_root - J_sole)^T t / n; the root body's rotational Jacobian has only
            # the free joint's columns, which are zeroed: on the hinges it is -(sum of the soles' J_r)^T t / n
            tau = tau0 - self._legs_jr.T @ u
        else:
            mujoco.mj_jacBody(model, data, None, self._jacr, self.root_body)
            jr_sum = sum_arrays([jr for _, _, jr in jacs])
            tau = tau0 + (m * self._jacr - jr_sum).T @ u
        r = R.ravel().tolist()
        t0, t1, t2 = t
        resid[3] -= r[0] * t0 + r[3] * t1 + r[6] * t2  # R^T t: the body frame
        resid[4] -= r[1] * t0 + r[4] * t1 + r[7] * t2
        resid[5] -= r[2] * t0 + r[5] * t1 + r[8] * t2
        return tau
