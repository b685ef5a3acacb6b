"""The corner forces: the root's desired generalized force as forces in friction cones at the sole corners.

:class:`ContactForces` solves ``min_lambda || A lambda - b ||^2 + eps || lambda ||^2, lambda >= 0`` (non-negative
least squares, :func:`scipy.optimize.nnls`) for the corners of the soles touching the floor; the root through the
floor (:mod:`artimo.sim.tracking.contact_forces`) turns the solution into the hinges' feed-forward and the residual.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from scipy.optimize import nnls

from artimo.sim.constants import FREE_DOFS
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.tracking.config import ContactForceConfig

__all__ = ["ContactForces", "sum_arrays"]


_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])
_ROLL, _LLOR = np.concatenate([_NEXT, _PREV]), np.concatenate([_PREV, _NEXT])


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
    x, _, info = _NNLS(A if A.flags.c_contiguous else np.ascontiguousarray(A), b, maxiter)
    if info == 3:
        raise RuntimeError("Maximum number of iterations reached.")  # as nnls
    return x


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis of (N, 3) arrays, without :func:`numpy.cross`'s overhead: component ``i``
    is ``a[i+1] b[i+2] - a[i+2] b[i+1]``, the same products and difference as written out (both products
    of each component in one call)."""
    p = a.take(_ROLL, axis=1) * b.take(_LLOR, axis=1)  # (N, 6): a_i+1 b_i+2, then a_i+2 b_i+1
    return p[:, :3] - p[:, 3:]


def sum_arrays(arrays: list[np.ndarray]) -> np.ndarray:
    """``arrays[0] + arrays[1] + ...`` left to right (as :func:`numpy.add.reduce` over a stack of them, the
    same bits), without stacking them first; the one array itself where there is one."""
    if len(arrays) == 1:
        return arrays[0]
    out = arrays[0] + arrays[1]
    for a in arrays[2:]:
        out += a
    return out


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
        self._E = config.edges
        self._unit_w = w == 1.0
        self._index = {g: k for k, g in enumerate(self.geoms)}  # sole geom -> its place in geoms
        self._geom_set = set(self.geoms)
        self._jac_views = [(g, self._jac[k, 0], self._jac[k, 1]) for k, g in enumerate(self.geoms)]
        self._selections: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
        self._systems: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def solve(self, model: mujoco.MjModel, data: mujoco.MjData, root_acc: np.ndarray | Sequence[float],
              touching: set[int]) -> tuple[np.ndarray, np.ndarray]:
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
        self._qacc[:FREE_DOFS] = root_acc
        mujoco.mj_mulM(model, data, self._Ma, self._qacc)
        b = self._Ma[:FREE_DOFS] + data.qfrc_bias[:FREE_DOFS]
        self.last_b = b
        # per touching sole box: its Jacobian at the centre, and its corners below corner_height;
        # a corner's Jacobian is J_p - [r]x J_r with r its offset from the centre
        sel = tuple(sorted(map(self._index.__getitem__, touching & self._geom_set)))
        jac, views = self._jac, self._jac_views
        for k in sel:
            g, jp, jr = views[k]
            mujoco.mj_jacGeom(model, data, jp, jr, g)
        self.geom_jacs = list(map(views.__getitem__, sel))
        if not sel:
            return self._none(b)
        ids, local = self._selection(sel)
        c = data.geom_xpos.take(ids, axis=0)  # (G, 3)
        r = local @ data.geom_xmat.take(ids, axis=0).reshape(-1, 3, 3).transpose(0, 2, 1)  # (G, 4, 3)
        corners = c[:, None, :] + r  # (G, 4, 3) world
        low = corners[:, :, 2] <= self.config.corner_height  # (G, 4)
        count = list(map(sum, low.tolist()))  # corners in contact per box (a few: Python, not numpy)
        P = sum(count)
        self.num_points = P
        if not P:
            return self._none(b)
        self.points = corners[low]  # (P, 3)
        r = r[low]
        starts, boxes, end = [], [], 0  # first point and jac index of each box with corners in contact
        for k, q in enumerate(count):
            if q:
                starts.append(end)
                boxes.append(sel[k])
                end += q
        n = P * self._E
        # A block per corner: J_c[:, :6]^T D. The free root's columns of a point's Jacobian are
        # [I, -[p - x]x R] (x the root's origin, R its rotation; its angular velocity is in the body
        # frame), so the block is D over R^T ((p - x) x D): no Jacobian needed
        q = (self.points - data.xpos[self._root])[:, None, :].take(_ROLL, axis=2)  # (P, 1, 6): q_i+1, then q_i+2
        qxD = q[:, :, :3] * self._D_prev - q[:, :, 3:] * self._D_next  # (P, E, 3): q x d_e
        scale = self._weight
        Aa, ba = self._system(n)
        # rows 0-3: the edges D of every corner, written once; with w = 1 the rows are the system's own
        A = Aa[:6] if self._unit_w else self._A[:, :n]
        A[3:] = (qxD.reshape(n, 3) @ data.xmat[self._root].reshape(3, 3)).T
        if self._unit_w:  # w A is A, w b is b (the same bits without the products)
            ba[:FREE_DOFS] = b / scale
        else:
            np.multiply(self._w[:, None], A, out=Aa[:6])
            ba[:FREE_DOFS] = self._w * b / scale
        lam = _solve_nnls(Aa, ba, 10 * n)  # in body weights
        lam *= scale
        f = lam.reshape(P, self._E) @ self.D.T  # (P, 3) corner forces
        self.forces = f
        fm = np.concatenate([f, _cross(r, f)], axis=1)  # (P, 6): each corner's force and moment about its box
        # per box the sum of its corners' (J_p^T f + J_r^T m): the boxes' sums (B, 2, 3) against their
        # Jacobians (B, 2, 3, nv) in one product; tau = bias - that, root entries zero
        Jt_f = jac.take(boxes, axis=0).reshape(-1, self._nv).T @ np.add.reduceat(fm, starts, axis=0).reshape(-1)
        tau = data.qfrc_bias - Jt_f
        tau[:FREE_DOFS] = 0.0
        return tau, b - A @ lam

    def _none(self, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """No corner on the floor: no forces, no feed-forward, the whole demand ``b`` is the residual."""
        self.num_points = 0
        self.points = np.zeros((0, 3))
        self.forces = np.zeros((0, 3))
        return np.zeros(self._nv), b

    def _selection(self, sel: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """The geom ids (G,) and box-frame corners (G, 4, 3) of the sole boxes ``sel`` (indices into
        :attr:`geoms`), made once per selection."""
        out = self._selections.get(sel)
        if out is None:
            out = self._selections[sel] = (np.array([self.geoms[k] for k in sel]), self._local_all[list(sel)])
        return out

    def _system(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The NNLS matrix (6 + n, n) and right-hand side (6 + n,) for ``n`` unknowns, contiguous, with the
        regularization rows written once (the solver leaves its arguments as they are)."""
        out = self._systems.get(n)
        if out is None:
            Aa = np.zeros((6 + n, n))
            Aa[:3] = self._A[:3, :n]
            Aa[6:] = np.sqrt(self.config.regularization) * np.eye(n)
            out = self._systems[n] = (Aa, np.zeros(6 + n))
        return out
