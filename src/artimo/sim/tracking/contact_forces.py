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
from collections.abc import Sequence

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
        self._held: tuple[np.ndarray, list[float], bool] | None = None
        self._calls = 0
        # per-call invariants and buffers: the gains as floats, whether the root body moves by its free
        # joint alone (its rotational Jacobian is then zero on every hinge), the soles' summed J_r of the
        # last solve, a 3-vector
        self._kp3, self._kd3 = [float(v) for v in self.kp], [float(v) for v in self.kd]
        self._root_free = bool(model.body_dofnum[self.root_body] == FREE_DOFS
                               and model.body_parentid[self.root_body] == 0)
        self._legs_jr: np.ndarray | None = None
        self._legs_jr_t: np.ndarray | None = None
        self._tau = np.zeros(model.nv)
        self._k = max(1, int(config.decimation))
        self._data: mujoco.MjData | None = None
        self._block: list[tuple[list[float], list[float], list[float], list[float]]] = []

    def bind(self, data: mujoco.MjData) -> None:
        """Views of ``data``'s fixed-size arrays that every update reads (MjData's buffers do not move): made
        once per ``data``."""
        if data is self._data:
            return
        self._data = data
        self._R9 = data.xmat[self.root_body]
        self._R33 = self._R9.reshape(3, 3)
        self._qpos7, self._qvel6 = data.qpos[0:7], data.qvel[0:6]
        self.forces.bind(data)

    def set_block(self, root_acc: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """A block's reference: the reference part of the desired root acceleration ``root_acc`` (S, 6) and the
        reference states ``q_ref`` (S, nq), ``v_ref`` (S, nv) of its control instants, read by
        :meth:`control_at`. What depends on the reference alone is made here once per block, in numpy with
        the operations of the per-update floats (elementwise, in the same order: the same bits): the
        reference root's world angular velocity ``R_ref v_ref``."""
        self.root_acc = root_acc
        qr, vr = q_ref[:, 0:7], v_ref[:, 3:6]
        Rr = _quat2mat(qr[:, 3], qr[:, 4], qr[:, 5], qr[:, 6])
        v0, v1, v2 = vr[:, 0], vr[:, 1], vr[:, 2]
        wr = np.stack([Rr[0] * v0 + Rr[1] * v1 + Rr[2] * v2, Rr[3] * v0 + Rr[4] * v1 + Rr[5] * v2,
                       Rr[6] * v0 + Rr[7] * v1 + Rr[8] * v2], axis=1)
        self._block = list(zip(root_acc.tolist(), qr.tolist(), v_ref[:, 0:6].tolist(), wr.tolist(), strict=True))

    def desired_root_acc(self, data: mujoco.MjData, step: int, q_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
        """(6,) the root acceleration to aim at (free-joint coordinates): reference plus PD on the root error."""
        self.bind(data)
        return np.array(self._desired(self._R9.tolist(), self._qpos7.tolist(), self._qvel6.tolist(),
                                      *self._reference(step, q_ref, v_ref)))

    def _reference(self, step: int, q_ref: np.ndarray, v_ref: np.ndarray
                   ) -> tuple[list[float], list[float], list[float], tuple[float, float, float]]:
        """The reference part of ``step``'s desired acceleration, the reference root pose and velocity, and its
        world angular velocity (floats), from ``q_ref`` (nq,) and ``v_ref`` (nv,) (:meth:`set_block`'s, per update)."""
        qr, vr = q_ref[0:7].tolist(), v_ref[0:6].tolist()
        Rr = _quat2mat(qr[3], qr[4], qr[5], qr[6])
        v0, v1, v2 = vr[3], vr[4], vr[5]
        wr = (Rr[0] * v0 + Rr[1] * v1 + Rr[2] * v2, Rr[3] * v0 + Rr[4] * v1 + Rr[5] * v2,
              Rr[6] * v0 + Rr[7] * v1 + Rr[8] * v2)
        return self.root_acc[step].tolist(), qr, vr, wr

    def _desired(self, R: list[float], qp: list[float], qv: list[float], ra: list[float], qr: list[float],
                 vr: list[float], wr: Sequence[float]) -> list[float]:
        """:meth:`desired_root_acc` as 6 Python floats, from the root's rotation ``R`` (9, row-major), pose
        ``qp`` (7) and velocity ``qv`` (6), and :meth:`_reference`'s: the 3-vectors and 3 x 3 rotations of a
        control update in floats, with MuJoCo's operations in its order (``mju_quat2Mat``, ``mju_mulMatVec3``,
        ``mju_mulMatTVec3``, the rotation error), so the same bits as in numpy and MuJoCo, without a
        microsecond of call overhead per 3-vector (``docs/tuning.md#physics-speed``)."""
        (p0, p1, p2), (d0, d1, d2) = self._kp3, self._kd3  # unrolled: no comprehension's call a step
        out = [ra[0] + (p0 * (qr[0] - qp[0]) + d0 * (vr[0] - qv[0])),
               ra[1] + (p1 * (qr[1] - qp[1]) + d1 * (vr[1] - qv[1])),
               ra[2] + (p2 * (qr[2] - qp[2]) + d2 * (vr[2] - qv[2]))]
        v0, v1, v2 = qv[3], qv[4], qv[5]  # the body-frame angular velocity, to world: R v
        w0, w1, w2 = R[0] * v0 + R[1] * v1 + R[2] * v2, R[3] * v0 + R[4] * v1 + R[5] * v2, \
            R[6] * v0 + R[7] * v1 + R[8] * v2
        e0, e1, e2 = _quat_error(qr[3:7], qp[3:7])
        kdr, kpr = self.kd_rot, self.kp_rot
        u0 = (wr[0] - w0) * kdr + kpr * e0  # kp e + kd (w_ref - w), world
        u1 = (wr[1] - w1) * kdr + kpr * e1
        u2 = (wr[2] - w2) * kdr + kpr * e2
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
        self.bind(data)
        R, qp = self._R9.tolist(), self._qpos7.tolist()
        ra = self._desired(R, qp, self._qvel6.tolist(), *self._reference(step, q_ref, v_ref))
        tau, resid = self._control(model, data, R, qp, ra, float(q_ref[2]))
        tau = tau.copy()
        tau[:FREE_DOFS] = 0.0
        return tau, np.array(resid)

    def control_at(self, model: mujoco.MjModel, data: mujoco.MjData, step: int
                   ) -> tuple[np.ndarray, list[float], list[float]]:
        """:meth:`control` at the block's instant ``step`` (:meth:`set_block`), for the control law's loop:
        ``tau`` (nv,; its root entries are not set, and it is a buffer the next call may overwrite), the
        residual (6 floats) and the root's rotation (9 floats, row-major)."""
        if data is not self._data:
            self.bind(data)
        ra, qr, vr, wr = self._block[step]
        R, qp = self._R9.tolist(), self._qpos7.tolist()
        tau, resid = self._control(model, data, R, qp, self._desired(R, qp, self._qvel6.tolist(), ra, qr, vr, wr),
                                   qr[2])
        return tau, resid, R

    def _control(self, model: mujoco.MjModel, data: mujoco.MjData, R: list[float], qp: list[float],
                 ra: list[float], z_ref: float) -> tuple[np.ndarray, list[float]]:
        """:meth:`control` for the desired acceleration ``ra`` (6 floats): ``tau`` (root entries not set; not to
        be written) and the residual (6 floats)."""
        b = None
        if self._held is None or self._calls % self._k == 0:
            touching = self._touching(data)
            if touching:
                b = self.forces.root_demand(model, data, ra)
                tau0, corner = self.forces.solve_demand(model, data, b, touching)
                # the corners' generalized root force, as b - (b - A lambda) (the residual of the solve)
                floor_force = [x - x for x in b] if corner is None else \
                    list(map(operator.sub, b, list(map(operator.sub, b, corner))))
                self._legs_jr = self._sole_rotation_sum()
                self._legs_jr_t = None if self._legs_jr is None else self._legs_jr.T
            else:
                tau0 = support_forces(model, data, self.h, self._jac, self._jacr, self.h.weight, None, 1.0,
                                      free_fall=self.free_fall)
                floor_force = [0.0] * FREE_DOFS
            self._held = (tau0, floor_force, bool(touching))
        self._calls += 1
        tau0, floor_force, in_contact = self._held
        # between solves the corner forces are held; the root's demand is recomputed every update
        if b is None:
            b = self.forces.root_demand(model, data, ra)
        resid = list(map(operator.sub, b, floor_force))
        if self.config.no_lift_above and qp[2] > z_ref and resid[2] > 0:
            resid[2] = 0.0  # a body above its reference is not held up
        if in_contact and self.config.torque_legs > 0:
            tau = self._torque_legs(model, data, tau0, resid, R)
        else:
            tau = tau0
        if self.toe_scale != 1.0:
            tau = tau.copy()
            tau[self.h.toe_dofs] *= self.toe_scale
        return tau, resid

    def _sole_rotation_sum(self) -> np.ndarray | None:
        """The last solve's soles' rotational Jacobians summed (3, nv), for :meth:`_torque_legs`; None where
        the root body's own rotational Jacobian is not only its free joint's (then the general product)."""
        jacs = self.forces.geom_jacs
        if not self._root_free or not jacs:
            return None
        return sum_arrays([jr for _, _, jr in jacs])

    def _torque_legs(self, model: mujoco.MjModel, data: mujoco.MjData, tau0: np.ndarray, resid: list[float],
                     R: list[float]) -> np.ndarray:
        """``tau0`` plus the share of the residual torque that goes between the root and the soles through
        the stance legs (capped; root entries not set), in a buffer the next call overwrites; ``resid``'s torque
        loses it (in place). ``R``: the root's rotation (9 floats, row-major)."""
        k = self.config.torque_legs  # k (R r) and t / m in floats: numpy's elementwise products, the same bits
        t0, t1, t2 = np.dot(self._R33, resid[3:6]).tolist()  # R @ r (np.dot: matmul's bits, fewer layers)
        t0, t1, t2 = _capped(k * t0, k * t1, k * t2, self.torque_cap)
        jacs = self.forces.geom_jacs
        m = len(jacs)
        u = [t0 / m, t1 / m, t2 / m]
        if self._legs_jr_t is not None:
            # sum over the soles of (J_root - J_sole)^T t / n; the root body's rotational Jacobian has only
            # the free joint's columns, which are zeroed: on the hinges it is -(sum of the soles' J_r)^T t / n
            tau = np.subtract(tau0, np.dot(self._legs_jr_t, u), out=self._tau)
        else:
            mujoco.mj_jacBody(model, data, None, self._jacr, self.root_body)
            jr_sum = sum_arrays([jr for _, _, jr in jacs])
            tau = np.add(tau0, (m * self._jacr - jr_sum).T @ np.array(u), out=self._tau)
        resid[3] -= R[0] * t0 + R[3] * t1 + R[6] * t2  # R^T t: the body frame
        resid[4] -= R[1] * t0 + R[4] * t1 + R[7] * t2
        resid[5] -= R[2] * t0 + R[5] * t1 + R[8] * t2
        return tau
