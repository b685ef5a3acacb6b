"""Implicit damping that the contact solver sees.

MuJoCo's ``implicitfast`` integrator damps the hinges implicitly: it solves the contacts with the mass
matrix ``M`` and then integrates ``(M + h D) qacc = f``, ``D`` the actuators' ``kv`` and the hinges'
damping. The contact forces were chosen for ``M``, so the contact points do not get the acceleration
the solver aimed at: a loaded sole slips by the difference every step (1.1-1.7 mm/s per step on the
loaded corners of a real walk). :class:`SolverDamping` moves that damping where the solver sees it:
``h D`` joins the hinges' armature (so ``M + h D`` is the matrix of both the solve and the integration)
and the damping force ``-D qdot`` is applied explicitly, the actuator's share clamped together with its
position part at the actuator's force limit, as MuJoCo clamps an actuator's whole force. For a diagonal
``D`` this is the same implicit Euler step as MuJoCo's, with contact forces that fit it.
"""

from __future__ import annotations

import copy
import importlib

import mujoco
import numpy as np

from artimo.errors import SimulationError

__all__ = ["SolverDamping", "index_view"]

#: the clip ufunc itself, ``min(max(x, lo), hi)`` elementwise in one call (:func:`numpy.clip` is a Python
#: wrapper around it, a few microseconds a call; the ``np.maximum``, ``np.minimum`` pair is two calls)
_clip: np.ufunc = importlib.import_module("numpy._core.umath" if hasattr(np, "_core") else "numpy.core.umath").clip


def index_view(index: np.ndarray) -> slice | np.ndarray:
    """``index`` (n,) as the slice it spans where it is contiguous and increasing (indexing with it is a view,
    not a gather), else ``index`` itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class SolverDamping:
    """A copy of ``model`` whose damping the solver sees, and the damping force to apply each step.

    Needs position actuators on single hinges or slides (gain ``kp``, bias ``-kp q - kv qdot``, gear 1,
    no activation dynamics) and an implicit integrator (``implicitfast`` or ``implicit``).

    Attributes:
        model: the copy to simulate (armature ``+ h D``, no actuator ``kv``, no hinge damping).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        if model.opt.integrator not in (mujoco.mjtIntegrator.mjINT_IMPLICITFAST, mujoco.mjtIntegrator.mjINT_IMPLICIT):
            raise SimulationError("solver damping replaces MuJoCo's implicit damping: it needs the implicitfast or "
                                  f"implicit integrator, got {mujoco.mjtIntegrator(model.opt.integrator).name}")
        joint = model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT
        if not (joint.all() and np.all(model.actuator_gear[:, 0] == 1.0)
                and np.all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_NONE)):
            raise SimulationError("solver damping needs position actuators on single joints (gear 1, no dynamics)")
        self.model = copy.deepcopy(model)
        m = self.model
        jnt = m.actuator_trnid[:, 0]
        self._dof = m.jnt_dofadr[jnt]  # (nu,)
        self._qadr = m.jnt_qposadr[jnt]
        self._gain = m.actuator_gainprm[:, 0].copy()
        self._bias = m.actuator_biasprm[:, :2].copy()  # constant and position terms
        self._kv = -m.actuator_biasprm[:, 2].copy()  # N m s/rad
        limited = m.actuator_forcelimited.astype(bool)
        self._lo = np.where(limited, m.actuator_forcerange[:, 0], -np.inf)
        self._hi = np.where(limited, m.actuator_forcerange[:, 1], np.inf)
        self._passive = m.dof_damping.copy()  # (nv,)
        self._unique = len(np.unique(self._dof)) == len(self._dof)  # one actuator per dof: plain indexing
        damping = self._passive.copy()
        np.add.at(damping, self._dof, self._kv)
        m.actuator_biasprm[:, 2] = 0.0
        m.dof_damping[:] = 0.0
        m.dof_armature[:] += m.opt.timestep * damping
        self.actuator_damping = np.zeros(m.nu)  # the last force() call's damping share per actuator, N m
        # per-step invariants and buffers (force() allocates nothing): the same operations, in place
        self._neg_passive = -self._passive
        self._dof_at = index_view(self._dof)  # views where the actuated dofs and qpos are contiguous
        self._qadr_at = index_view(self._qadr)
        self._bias0, self._bias1 = self._bias[:, 0].copy(), self._bias[:, 1].copy()
        self._any_bias0 = bool(np.any(self._bias0 != 0.0))
        self._out = np.zeros(m.nv)
        self._sliced = isinstance(self._dof_at, slice) and isinstance(self._qadr_at, slice)
        # without passive damping on one actuator per contiguous dof the actuators' share is written where
        # the force has it: actuator_damping is a view of the force's actuated entries
        self._in_place = not np.any(self._passive != 0.0) and self._unique and isinstance(self._dof_at, slice)
        if self._in_place:
            self.actuator_damping = self._out[self._dof_at]
        self._any_passive = bool(np.any(self._passive != 0.0))  # else -damping qdot is zero: not computed
        self._data: mujoco.MjData | None = None
        self._views: tuple[np.ndarray, ...] = ()
        self._pos = np.zeros(m.nu)
        self._tmp = np.zeros(m.nu)

    def force(self, data: mujoco.MjData) -> np.ndarray:
        """The damping force (nv,), N m, at ``data``'s state and controls: ``-damping qdot`` on every dof,
        the actuators' ``-kv qdot`` reduced so that position and damping parts together stay within the
        actuator's force range (MuJoCo then clamps the position part alone).

        The returned array and :attr:`actuator_damping` are buffers that the next call overwrites."""
        if data is not self._data:  # views of data's fixed buffers, made once
            self._data = data
            self._views = (data.qvel, data.ctrl, data.qpos[self._qadr_at], data.qvel[self._dof_at])
        qd, ctrl, q_act, qd_act = self._views
        if not self._sliced:  # gathers, not views: read every step
            q_act, qd_act = data.qpos[self._qadr_at], qd[self._dof_at]
        out, pos, tmp, ad = self._out, self._pos, self._tmp, self.actuator_damping
        if self._any_passive:
            np.multiply(self._neg_passive, qd, out=out)
        np.multiply(self._gain, ctrl, out=pos)  # gain ctrl + bias0 + bias1 q
        if self._any_bias0:  # + 0 changes nothing (position actuators have no constant term)
            pos += self._bias0
        np.multiply(q_act, self._bias1, out=tmp)
        pos += tmp
        np.multiply(qd_act, self._kv, out=tmp)  # clip(pos - kv qd) - clip(pos)
        np.subtract(pos, tmp, out=ad)
        _clip(ad, self._lo, self._hi, out=ad)
        _clip(pos, self._lo, self._hi, out=tmp)
        ad -= tmp
        if self._in_place:  # ad is out's actuated slice, the other entries stay zero (0 + ad is ad)
            pass
        elif not self._any_passive and self._unique:
            out[self._dof_at] = ad
        elif self._unique:
            out[self._dof_at] += ad
        else:
            if not self._any_passive:
                out[:] = 0.0
            np.add.at(out, self._dof, ad)
        return out
