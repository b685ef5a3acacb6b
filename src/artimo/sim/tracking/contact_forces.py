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

import math

import mujoco
import numpy as np
from scipy.optimize import nnls

from artimo.sim.constants import FREE_DOFS, ROOT_QUAT
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.tracking.balance import support_forces
from artimo.sim.tracking.config import ContactForceConfig
from artimo.sim.tracking.rotation_error import quat_error

__all__ = ["ContactForces", "RootThroughFloor", "reference_root_acc"]


_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])


def _nnls_core():
    """SciPy's compiled Lawson-Hanson routine behind :func:`scipy.optimize.nnls`, or None.

    ``nnls`` spends about as long checking and copying its arguments as solving a 40 x 32 problem;
    the routine it calls (``scipy.optimize._nnls._nnls``, not public) is used directly where it is
    there and answers a small problem exactly as ``nnls`` does, else ``nnls`` itself.
    """
    try:
        from scipy.optimize._nnls import _nnls as core
        A = np.array([[1.0, 0.5], [0.0, 1.0], [1.0, 1.0]])
        b = np.array([1.0, -1.0, 2.0])
        x, rnorm, info = core(A.copy(), b.copy(), 20)
        ref, ref_norm = nnls(A, b, maxiter=20)
        if np.array_equal(x, ref) and rnorm == ref_norm and info == 1:
            return core
    except (ImportError, TypeError, ValueError):
        pass
    return None


_NNLS = _nnls_core()


def _solve_nnls(A: np.ndarray, b: np.ndarray, maxiter: int) -> np.ndarray:
    """:func:`scipy.optimize.nnls` of ``A`` (m, n) and ``b`` (m,) (finite, float64), its solution (n,)."""
    if _NNLS is None:
        return nnls(A, b, maxiter=maxiter)[0]
    x, _, info = _NNLS(np.ascontiguousarray(A), b, maxiter)
    if info == 3:
        raise RuntimeError("Maximum number of iterations reached.")  # as nnls
    return x


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (broadcast), without :func:`numpy.cross`'s overhead: component ``i`` is
    ``a[i+1] b[i+2] - a[i+2] b[i+1]``, the same products and difference as written out."""
    return a[..., _NEXT] * b[..., _PREV] - a[..., _PREV] * b[..., _NEXT]


class ContactForces:
    """Distributes the desired root force over the sole corners in contact (see the module doc).

    Args:
        humanoid: the model.
        friction: the floor's friction coefficient.
        config: the distribution's settings.
    """

    def __init__(self, humanoid: Humanoid, friction: float, config: ContactForceConfig = ContactForceConfig()):
        model = humanoid.model
        self.h = humanoid
        self.config = config
        mu = config.friction_margin * friction
        th = 2 * np.pi * np.arange(config.edges) / config.edges
        D = np.stack([mu * np.cos(th), mu * np.sin(th), np.ones_like(th)], axis=0)  # (3, E)
        self.D = D / np.linalg.norm(D, axis=0, keepdims=True)
        self.corners = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)])
        self.geoms = [int(g) for g in humanoid.foot_geoms]
        self._Ma = np.zeros(model.nv)
        self._qacc = np.zeros(model.nv)
        w = config.angular_weight
        self._w = np.array([1.0, 1.0, 1.0, w, w, w])
        self.geom_jacs: list[tuple[int, np.ndarray, np.ndarray]] = []  # the last solve's (geom, J_p, J_r)
        self._local = {g: self.corners * model.geom_size[g] for g in self.geoms}  # corners in the box frame
        nmax = 4 * len(self.geoms) * config.edges
        self._Aa = np.zeros((6 + nmax, nmax))
        self._Aa[6:, :] = np.sqrt(config.regularization) * np.eye(nmax)
        self._ba = np.zeros(6 + nmax)
        self.num_points = 0
        self.last_b = np.zeros(6)  # the last solve's generalized root force asked for
        self.points = np.zeros((0, 3))  # the last solve's corners (P, 3), world m
        self.forces = np.zeros((0, 3))  # and their forces on the body (P, 3), world N
        # per-model invariants, read once: the body weight, the edges' components for r x D, and one
        # Jacobian buffer (J_p, J_r) per sole geom that every solve refills (mj_jac zeroes it first)
        self._weight = humanoid.weight
        self._nv = model.nv
        self._DT = self.D.T.copy()  # (E, 3)
        self._D_next, self._D_prev = self._DT[None, :, _NEXT], self._DT[None, :, _PREV]
        self._jac = np.zeros((len(self.geoms), 2, 3, model.nv))  # per sole geom: J_p, J_r
        self._local_all = np.stack([self._local[g] for g in self.geoms]) if self.geoms else np.zeros((0, 4, 3))
        self._root = int(humanoid.body_ids[humanoid.root])  # the body of the free joint (dofs 0-5)
        self._A = np.zeros((6, nmax))
        self._A[:3] = np.tile(self.D, nmax // config.edges)

    def solve(self, model: mujoco.MjModel, data: mujoco.MjData, root_acc: np.ndarray, touching: set[int]
              ) -> tuple[np.ndarray, np.ndarray]:
        """Hinge feed-forward and root residual for the desired root acceleration.

        Args:
            data: the simulation (kinematics and mass matrix of the current state).
            root_acc: (6,) desired root acceleration in the free joint's coordinates (linear world
                m/s^2, angular body frame rad/s^2).
            touching: ids of the sole geoms touching the floor.

        Returns:
            ``tau`` (nv,) generalized forces for the hinges (root entries zero) and ``residual`` (6,)
            the generalized root force the floor cannot supply (N, N m in the free joint's coordinates).
            :attr:`geom_jacs` holds the touching geoms' Jacobians until the next solve refills them.
        """
        height = self.config.corner_height
        self._qacc[:FREE_DOFS] = root_acc
        mujoco.mj_mulM(model, data, self._Ma, self._qacc)
        b = self._Ma[:FREE_DOFS] + data.qfrc_bias[:FREE_DOFS]
        self.last_b = b
        # per touching sole box: its Jacobian at the centre, and its corners below corner_height;
        # a corner's Jacobian is J_p - [r]x J_r with r its offset from the centre
        sel = [k for k, g in enumerate(self.geoms) if g in touching]
        jac = self._jac
        for k in sel:
            mujoco.mj_jacGeom(model, data, jac[k, 0], jac[k, 1], self.geoms[k])
        self.geom_jacs = [(self.geoms[k], jac[k, 0], jac[k, 1]) for k in sel]
        tau = np.zeros(self._nv)
        if not sel:
            self.num_points = 0
            self.points = np.zeros((0, 3))
            self.forces = np.zeros((0, 3))
            return tau, b
        ids = [self.geoms[k] for k in sel]
        c = data.geom_xpos[ids]  # (G, 3)
        r = self._local_all[sel] @ data.geom_xmat[ids].reshape(-1, 3, 3).transpose(0, 2, 1)  # (G, 4, 3)
        low = (c[:, None, 2] + r[:, :, 2]) <= height  # (G, 4)
        count = [sum(row) for row in low.tolist()]  # corners in contact per box (a few: Python, not numpy)
        P = sum(count)
        self.num_points = P
        if not P:
            self.points = np.zeros((0, 3))
            self.forces = np.zeros((0, 3))
            return tau, b
        self.points = (c[:, None, :] + r)[low]  # (P, 3)
        r = r[low]
        spans, end = [], 0  # (geom_jacs entry, first point, end) of each box with corners in contact
        for k, q in enumerate(count):
            if q:
                spans.append((k, end, end + q))
                end += q
        E = self.D.shape[1]
        n = P * E
        # A block per corner: J_c[:, :6]^T D. The free root's columns of a point's Jacobian are
        # [I, -[p - x]x R] (x the root's origin, R its rotation; its angular velocity is in the body
        # frame), so the block is D over R^T ((p - x) x D): no Jacobian needed
        q = self.points - data.xpos[self._root]
        qxD = q[:, None, _NEXT] * self._D_prev - q[:, None, _PREV] * self._D_next  # (P, E, 3): q x d_e
        A = self._A[:, :n]  # rows 0-3: the edges D of every corner, written once
        A[3:] = (qxD.reshape(n, 3) @ data.xmat[self._root].reshape(3, 3)).T
        scale = self._weight
        self._Aa[:6, :n] = self._w[:, None] * A
        self._ba[:FREE_DOFS] = self._w * b / scale
        lam = _solve_nnls(self._Aa[: 6 + n, :n], self._ba[: 6 + n], 10 * n)  # in body weights
        lam *= scale
        f = lam.reshape(P, E) @ self.D.T  # (P, 3) corner forces
        self.forces = f
        fm = np.concatenate([f, _cross(r, f)], axis=1)  # (P, 6): each corner's force and moment about its box
        # per box the sum of its corners' (J_p^T f + J_r^T m): the boxes' sums (B, 2, 3) against their
        # Jacobians (B, 2, 3, nv) in one product
        starts = [a for _, a, _ in spans]
        boxes = [sel[k] for k, _, _ in spans]
        tau -= self._jac[boxes].reshape(-1, self._nv).T @ np.add.reduceat(fm, starts, axis=0).reshape(-1)
        residual = b - A @ lam
        tau += data.qfrc_bias
        tau[:FREE_DOFS] = 0.0
        return tau, residual


def reference_root_acc(ref_qacc: np.ndarray, frames: np.ndarray, config: ContactForceConfig) -> np.ndarray:
    """The desired root acceleration's reference part, (S, 6) free-joint coordinates: ``ref_qacc``'s root rows
    (F, nv) Gaussian-smoothed over ``config.reference_acc_sigma`` frames, times ``config.reference_acc``, at the
    fractional reference frames ``frames`` (S,) of the control instants."""
    from scipy.ndimage import gaussian_filter1d

    F = ref_qacc.shape[0]
    a = gaussian_filter1d(ref_qacc[:, 0:6], sigma=config.reference_acc_sigma, axis=0, mode="nearest")
    x = np.clip(frames, 0, F - 1)
    i0 = np.minimum(np.floor(x).astype(int), max(F - 2, 0))
    w = (x - i0)[:, None]
    return config.reference_acc * ((1 - w) * a[i0] + w * a[np.minimum(i0 + 1, F - 1)])


class RootThroughFloor:
    """The tracker's root control through the floor (see the module doc), one call per control update.

    Args:
        humanoid: the model.
        ref_qacc: (F, nv) the reference accelerations per frame.
        frames: (S,) the reference time in frames of every control instant.
        config: the distribution's settings.
        kp, kd: (3,) position gains on the root's position error, s^-2 and s^-1 (x, y, z).
        kp_rot, kd_rot: orientation gains, s^-2 and s^-1.
        torque_cap: cap on the residual torque produced through the stance legs, N m.
        toe_scale: factor on the toe hinges' feed-forward.
        free_fall: in flight, the hinges' feed-forward keeps their accelerations at zero with the root free.
    """

    def __init__(self, humanoid: Humanoid, ref_qacc: np.ndarray, frames: np.ndarray,
                 config: ContactForceConfig, *, kp: np.ndarray, kd: np.ndarray, kp_rot: float, kd_rot: float,
                 torque_cap: float, toe_scale: float = 1.0, free_fall: bool = False):
        model = humanoid.model
        self.h = humanoid
        self.config = config
        mu = float(model.geom_friction[humanoid.foot_geoms[0], 0]) if humanoid.foot_geoms else 1.0
        self.forces = ContactForces(humanoid, mu, config)
        #: (S, 6) the reference root acceleration of every control instant (the streaming tracker sets it per block)
        self.root_acc = reference_root_acc(ref_qacc, frames, config)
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
        self._held: tuple[np.ndarray, np.ndarray, bool] | None = None
        self._calls = 0

    def desired_root_acc(self, data: mujoco.MjData, step: int, q_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
        """(6,) the root acceleration to aim at (free-joint coordinates): reference plus PD on the root error."""
        R, qvel, w, w_ref = data.xmat[self.root_body], data.qvel, self._w, self._w_ref  # R: (9,) row-major
        mujoco.mju_quat2Mat(self._Rr, q_ref[ROOT_QUAT])
        mujoco.mju_mulMatVec3(w, R, qvel[3:6])  # 3 x 3 products in MuJoCo, not BLAS
        mujoco.mju_mulMatVec3(w_ref, self._Rr, v_ref[3:6])
        ra = self.root_acc[step].copy()
        ra[0:3] += self.kp * (q_ref[0:3] - data.qpos[0:3]) + self.kd * (v_ref[0:3] - qvel[0:3])
        w_ref -= w
        w_ref *= self.kd_rot
        w_ref += self.kp_rot * quat_error(q_ref[ROOT_QUAT], data.qpos[ROOT_QUAT])
        mujoco.mju_mulMatTVec3(w, R, w_ref)  # R^T (kp e + kd (w_ref - w))
        ra[3:6] += w
        return ra

    def _touching(self, data: mujoco.MjData) -> set[int]:
        """The sole geoms in contact with the floor."""
        if data.ncon == 0:
            return set()
        con = data.contact
        floor, feet = self.floor, self.feet
        return {b if a == floor else a for a, b in zip(con.geom1.tolist(), con.geom2.tolist(), strict=True)
                if (a == floor and b in feet) or (b == floor and a in feet)}

    def control(self, model: mujoco.MjModel, data: mujoco.MjData, step: int, q_ref: np.ndarray,
                v_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hinge feed-forward ``tau`` (nv,) and the root residual (6,) (N, N m in the free joint's
        coordinates: world force, body-frame torque) that the assist may supply."""
        ra = self.desired_root_acc(data, step, q_ref, v_ref)
        k = max(1, int(self.config.decimation))
        if self._held is None or self._calls % k == 0:
            touching = self._touching(data)
            if touching:
                tau0, resid = self.forces.solve(model, data, ra, touching)
                floor_force = self.forces.last_b - resid  # the corner forces' generalized root force
            else:
                tau0 = support_forces(model, data, self.h, self._jac, self._jacr, self.h.weight, None, 1.0,
                                      free_fall=self.free_fall)
                floor_force = np.zeros(6)
            self._held = (tau0, floor_force, bool(touching))
        self._calls += 1
        tau0, floor_force, in_contact = self._held
        # between solves the corner forces are held; the root's demand is recomputed every update
        self._qacc[:FREE_DOFS] = ra
        mujoco.mj_mulM(model, data, self._Ma, self._qacc)
        resid = self._Ma[:FREE_DOFS] + data.qfrc_bias[:FREE_DOFS] - floor_force
        if self.config.no_lift_above and data.qpos[2] > q_ref[2] and resid[2] > 0:
            resid = resid.copy()
            resid[2] = 0.0  # a body above its reference is not held up
        tau = tau0.copy()
        if in_contact and self.config.torque_legs > 0:
            # the torque the corners cannot give: between the root and the soles, through the stance legs
            R = data.xmat[self.root_body].reshape(3, 3)
            t = self.config.torque_legs * (R @ resid[3:6])
            n = math.sqrt(t.dot(t))  # np.linalg.norm's own sum, without its wrapper
            if n > self.torque_cap:
                t *= self.torque_cap / n
            mujoco.mj_jacBody(model, data, None, self._jacr, self.root_body)
            jacs = self.forces.geom_jacs
            # sum over the soles of (J_root - J_sole)^T t / n: between the root and each sole
            jr_sum = jacs[0][2] if len(jacs) == 1 else np.add.reduce([jr for _, _, jr in jacs])
            tau += (len(jacs) * self._jacr - jr_sum).T @ (t / len(jacs))
            tau[:FREE_DOFS] = 0.0
            resid = resid.copy()
            resid[3:6] -= R.T @ t
        if self.toe_scale != 1.0:
            tau[self.h.toe_dofs] *= self.toe_scale
        tau[:FREE_DOFS] = 0.0
        return tau, resid
