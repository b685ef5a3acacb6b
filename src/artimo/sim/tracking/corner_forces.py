"""The corner forces: the root's desired generalized force as forces in friction cones at the sole corners.

:class:`ContactForces` solves ``min_lambda || A lambda - b ||^2 + eps || lambda ||^2, lambda >= 0`` (non-negative
least squares, :func:`scipy.optimize.nnls`) for the corners of the soles touching the floor; the root through the
floor (:mod:`artimo.sim.tracking.contact_forces`) turns the solution into the hinges' feed-forward and the residual.
"""

from __future__ import annotations

import itertools
import operator
from collections.abc import Sequence
from dataclasses import dataclass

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
        self.points = np.zeros((0, 3))  # the last solve's corners (P, 3), world m
        self.forces = np.zeros((0, 3))  # and their forces on the body (P, 3), world N
        # per-model invariants, read once: the body weight, the edges' components for r x D; the buffers of
        # each set of touching boxes (_layout) and of each problem size (_system) are made on first use
        self._weight = humanoid.weight
        self._nv = model.nv
        self._DT = self.D.T.copy()  # (E, 3)
        self._D_both = np.concatenate([self._DT[None, :, _PREV], self._DT[None, :, _NEXT]], axis=2)  # (1, E, 6)
        self._starts: dict[tuple[int, ...], list[int]] = {}  # the first corner of each box, per corner counts
        self._local_all = np.stack([self._local[g] for g in self.geoms]) if self.geoms else np.zeros((0, 4, 3))
        self._root = int(humanoid.body_ids[humanoid.root])  # the body of the free joint (dofs 0-5)
        self._A = np.zeros((6, nmax))
        self._A[:3] = np.tile(self.D, nmax // config.edges)
        self._E = config.edges
        self._unit_w = w == 1.0
        self._index = {g: k for k, g in enumerate(self.geoms)}  # sole geom -> its place in geoms
        self._geom_set = set(self.geoms)
        self._layouts: dict[tuple[int, ...], _Layout] = {}
        self._systems: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._D_t = self.D.T  # the transposed view (the corner forces' product reads it so)
        self._qacc6, self._Ma6 = self._qacc[:FREE_DOFS], self._Ma[:FREE_DOFS]
        self._b: list[float] = [0.0] * FREE_DOFS
        self._data: mujoco.MjData | None = None

    @property
    def last_b(self) -> np.ndarray:
        """(6,) the last solve's generalized root force asked for, N and N m (free-joint coordinates)."""
        return np.array(self._b)

    def bind(self, data: mujoco.MjData) -> None:
        """Views of ``data``'s fixed-size arrays that every solve reads (MjData's buffers do not move):
        made once per ``data``, not a microsecond per view and solve."""
        if data is self._data:
            return
        self._data = data
        self._bias6 = data.qfrc_bias[:FREE_DOFS]
        self._x_root = data.xpos[self._root]
        self._R_root = data.xmat[self._root].reshape(3, 3)

    def root_demand(self, model: mujoco.MjModel, data: mujoco.MjData, root_acc: Sequence[float]) -> list[float]:
        """``b = M_r a + h_r`` (6 floats): the generalized root force of the root acceleration ``root_acc`` (6,)
        with the hinges' accelerations zero (``mj_mulM``; the sum elementwise, as numpy's)."""
        if data is not self._data:
            self.bind(data)
        self._qacc6[:] = root_acc
        mujoco.mj_mulM(model, data, self._Ma, self._qacc)
        return list(map(operator.add, self._Ma6.tolist(), self._bias6.tolist()))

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
        b = self.root_demand(model, data, list(root_acc))
        tau, floor = self.solve_demand(model, data, b, touching)
        tau[:FREE_DOFS] = 0.0
        return tau, np.array(b if floor is None else list(map(operator.sub, b, floor)))

    def solve_demand(self, model: mujoco.MjModel, data: mujoco.MjData, b: list[float], touching: set[int]
                     ) -> tuple[np.ndarray, list[float] | None]:
        """:meth:`solve` for the root demand ``b`` (6 floats, :meth:`root_demand`): ``tau`` (nv,; its root
        entries are not set) and ``A lambda`` (6 floats, the corners' generalized root force; None without
        corners on the floor). ``tau`` is the caller's until the next solve."""
        if data is not self._data:
            self.bind(data)
        self._b = b
        # per touching sole box: its Jacobian at the centre, and its corners below corner_height;
        # a corner's Jacobian is J_p - [r]x J_r with r its offset from the centre
        key = tuple(sorted(touching))
        lay = self._layouts.get(key)
        if lay is None:
            lay = self._layouts[key] = self._layout(key)
        self.geom_jacs = lay.jacs
        for g, jp, jr in lay.jacs:
            mujoco.mj_jacGeom(model, data, jp, jr, g)
        if not len(lay.ids):
            return self._none()
        data.geom_xpos.take(lay.ids, axis=0, out=lay.c)  # (G, 3)
        data.geom_xmat.take(lay.ids, axis=0, out=lay.xmat)  # (G, 9); lay.xmat_t: (G, 3, 3) transposed
        r = np.matmul(lay.local, lay.xmat_t, out=lay.r)  # (G, 4, 3) the corners' offsets, world
        corners = np.add(lay.c_b, r, out=lay.corners)  # (G, 4, 3) world
        low = np.less_equal(lay.corners_z, self.config.corner_height, out=lay.low)  # (G, 4)
        count = list(map(sum, low.tolist()))  # corners in contact per box (a few: Python, not numpy)
        P = sum(count)
        self.num_points = P
        if not P:
            return self._none()
        if P == 4 * len(count):  # every corner down (flat soles): all of them, no mask to apply
            self.points = points = corners.reshape(P, 3).copy()  # (P, 3)
            r = r.reshape(P, 3)
        else:
            self.points = points = corners[low]
            r = r[low]
        if 0 in count:  # first point of each box with corners in contact, and its Jacobian slots
            starts, boxes, end = [], [], 0
            for k, q in enumerate(count):
                if q:
                    starts.append(end)
                    boxes.append(k)
                    end += q
            jac = lay.jac.take(boxes, axis=0).reshape(-1, self._nv).T
        else:
            known = self._starts.get(key_c := tuple(count))
            if known is None:
                known = self._starts[key_c] = list(itertools.accumulate(count[:-1], initial=0))
            starts = known
            jac = lay.jac_t
        n = P * self._E
        # A block per corner: J_c[:, :6]^T D. The free root's columns of a point's Jacobian are
        # [I, -[p - x]x R] (x the root's origin, R its rotation; its angular velocity is in the body
        # frame), so the block is D over R^T ((p - x) x D): no Jacobian needed
        q = np.subtract(points, self._x_root).take(_ROLL, axis=1)[:, None, :]  # (P, 1, 6): q_i+1, then q_i+2
        p = q * self._D_both  # (P, E, 6): q_i+1 d_i+2, then q_i+2 d_i+1 (both products in one call)
        qxD = np.subtract(p[:, :, :3], p[:, :, 3:])  # (P, E, 3): q x d_e
        scale = self._weight
        Aa, ba, A, A_rot, ba6 = self._system(n)
        # rows 0-3: the edges D of every corner, written once; with w = 1 the rows are the system's own
        A_rot[...] = np.dot(qxD.reshape(n, 3), self._R_root).T  # np.dot: matmul's bits (BLAS), fewer layers
        if self._unit_w:  # w A is A, w b is b (the same bits without the products)
            ba6[:] = [x / scale for x in b]  # b / scale in floats: numpy's division, the same bits
        else:
            np.multiply(self._w[:, None], A, out=Aa[:6])
            np.divide(self._w * b, scale, out=ba6)
        lam = _solve_nnls(Aa, ba, 10 * n)  # in body weights
        lam *= scale
        f = np.dot(lam.reshape(P, self._E), self._D_t)  # (P, 3) corner forces
        self.forces = f
        fm = np.empty((P, 6))  # (P, 6): each corner's force and moment about its box
        fm[:, :3] = f
        p = r.take(_ROLL, axis=1)
        p *= f.take(_LLOR, axis=1)  # r_i+1 f_i+2, then r_i+2 f_i+1
        np.subtract(p[:, :3], p[:, 3:], out=fm[:, 3:])
        # per box the sum of its corners' (J_p^T f + J_r^T m): the boxes' sums (B, 2, 3) against their
        # Jacobians (B, 2, 3, nv) in one product; tau = bias - that (its root entries are not used: not zeroed)
        tau = data.qfrc_bias - np.dot(jac, np.add.reduceat(fm, starts, axis=0).reshape(-1))
        return tau, np.dot(A, lam).tolist()

    def _none(self) -> tuple[np.ndarray, None]:
        """No corner on the floor: no forces, no feed-forward (the whole demand is the residual)."""
        self.num_points = 0
        self.points = np.zeros((0, 3))
        self.forces = np.zeros((0, 3))
        return np.zeros(self._nv), None

    def _layout(self, key: tuple[int, ...]) -> _Layout:
        """The buffers of the sole boxes among the touching geoms ``key`` (sorted ids), in :attr:`geoms`'
        order, made once per set of boxes."""
        sel = sorted(self._index[g] for g in key if g in self._geom_set)
        G, nv = len(sel), self._nv
        jac = np.zeros((G, 2, 3, nv))  # per box: J_p, J_r, refilled by every solve (mj_jac zeroes them)
        xmat = np.zeros((G, 9))
        corners = np.zeros((G, 4, 3))
        c = np.zeros((G, 3))
        ids = np.array([self.geoms[k] for k in sel], dtype=np.intp)
        jacs = [(self.geoms[k], jac[j, 0], jac[j, 1]) for j, k in enumerate(sel)]
        return _Layout(ids=ids, jacs=jacs, jac=jac, jac_t=jac.reshape(-1, nv).T, local=self._local_all[sel], c=c,
                       c_b=c[:, None, :], xmat=xmat, xmat_t=xmat.reshape(-1, 3, 3).transpose(0, 2, 1),
                       r=np.zeros((G, 4, 3)), corners=corners, corners_z=corners[:, :, 2], low=np.zeros((G, 4), bool))

    def _system(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The NNLS matrix (6 + n, n) and right-hand side (6 + n,) for ``n`` unknowns, contiguous, with the
        regularization rows written once (the solver leaves its arguments as they are), and the views a solve
        writes: ``A`` (the weighted rows 0-6 with unit weights, else the unweighted buffer), its rotational rows,
        the right-hand side's first 6."""
        out = self._systems.get(n)
        if out is None:
            Aa = np.zeros((6 + n, n))
            Aa[:3] = self._A[:3, :n]
            Aa[6:] = np.sqrt(self.config.regularization) * np.eye(n)
            ba = np.zeros(6 + n)
            A = Aa[:6] if self._unit_w else self._A[:, :n]
            out = self._systems[n] = (Aa, ba, A, A[3:], ba[:FREE_DOFS])
        return out


@dataclass(frozen=True)
class _Layout:
    """A solve's buffers for one set of touching sole boxes (G of them, in :attr:`ContactForces.geoms`' order).

    Attributes:
        ids: the boxes' geom ids; jacs: (geom, J_p, J_r) per box, views of ``jac`` (G, 2, 3, nv);
        jac_t: ``jac`` as one (nv, 6 G) matrix; local: (G, 4, 3) the corners in the box frames; c, c_b: the
        box centres (G, 3) and as (G, 1, 3); xmat, xmat_t: the box rotations (G, 9) and transposed (G, 3, 3);
        r, corners: the corners' offsets and world positions (G, 4, 3); corners_z: their heights (G, 4);
        low: whether each is in contact (G, 4).
    """

    ids: np.ndarray
    jacs: list[tuple[int, np.ndarray, np.ndarray]]
    jac: np.ndarray
    jac_t: np.ndarray
    local: np.ndarray
    c: np.ndarray
    c_b: np.ndarray
    xmat: np.ndarray
    xmat_t: np.ndarray
    r: np.ndarray
    corners: np.ndarray
    corners_z: np.ndarray
    low: np.ndarray
