"""The tracking control law, the one both ``artimo record`` and ``artimo play`` run.

A *block* is a run of control instants (physics steps) with their targets, computed from the reference
frames the tracker can see: the whole clip for a recorded clip (one block), the look-ahead window for the
live loop (one block per 30 fps frame). :func:`control_targets` turns a reference and the instants' times
into :class:`Targets`; :class:`ControlLaw` writes one instant's control into ``MjData``: the position
actuators' targets (the hinges' PD), the reference velocities through the damping, the ankle and toe
strategies, the root through the floor (:mod:`artimo.sim.tracking.contact_forces`) or the virtual-model
support and balance through the stance legs (:mod:`artimo.sim.tracking.balance`), and the capped root
assist (residual force control, Yuan & Kitani 2020).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.sim.constants import FREE_DOFS, body_inertia, body_scale
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.humanoid.reference import Reference, interpolate
from artimo.sim.tracking.ankle import AnkleController, toe_joints
from artimo.sim.tracking.balance import (
    _capped,
    assist_wrench,
    balance_wrench,
    inverse_feedforward,
    support_forces,
)
from artimo.sim.tracking.config import ContactForceConfig, TrackConfig
from artimo.sim.tracking.contact_forces import RootThroughFloor
from artimo.sim.tracking.solver_damping import index_view
from artimo.sim.tracking.toe_plant import planted_toe_quats

__all__ = ["AssistRecord", "ControlLaw", "Targets", "control_targets", "frame_assist", "reference_root_acc",
           "root_through_floor"]

#: one control instant's assist (:attr:`ControlLaw.record`)
AssistRecord = np.ndarray | tuple[float, float, float, float, float, float, list[float]]


def frame_assist(records: list[AssistRecord], n: int) -> np.ndarray:
    """(6,) the sum of the instants' assists ``records`` (force, torque; world), left to right, over ``n``:
    a frame's mean. The body-frame torques of the root through the floor are turned to the world here, all
    in one product (a stack of 3 x 3 products gives the bits of each alone)."""
    if all(isinstance(r, tuple) for r in records):
        rows = np.array([r[:6] for r in records])
        R = np.array([r[6] for r in records]).reshape(-1, 3, 3)
        rows[:, 3:6] = (R @ rows[:, 3:6, None])[:, :, 0]
    else:
        rows = np.array([r if isinstance(r, np.ndarray) else frame_assist([r], 1) for r in records])
    return np.add.reduce(rows, axis=0) / n


def root_through_floor(humanoid: Humanoid, config: TrackConfig, torque_cap: float) -> RootThroughFloor:
    """The root-through-floor controller with ``config``'s balance gains (``balance_vertical`` times them
    for the height), its contact settings, toe factor and flight mode.

    Args:
        torque_cap: cap on the residual torque through the stance legs, N m.
    """
    v = config.balance_vertical
    return RootThroughFloor(
        humanoid, config.contact,
        kp=config.balance_kp * np.array([1.0, 1.0, v]), kd=config.balance_kd * np.array([1.0, 1.0, v]),
        kp_rot=config.balance_kp_rot, kd_rot=config.balance_kd_rot, torque_cap=torque_cap,
        toe_scale=config.toe_scale, free_fall=config.flight_free_fall)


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



def _lerp_frames(table: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Rows of ``table`` (F, n), one per frame, linearly interpolated at fractional ``frames`` (S,): (S, n)."""
    F = table.shape[0]
    x = np.clip(frames, 0, F - 1)
    i0 = np.minimum(np.floor(x).astype(int), F - 2)
    a = (x - i0)[:, None]
    return (1 - a) * table[i0] + a * table[i0 + 1]


@dataclass(frozen=True)
class Targets:
    """What the controller aims at over one block, one row per control instant (S of them).

    Attributes:
        q, v: (S, nq), (S, nv) the reference state at the end of each physics step.
        ctrl, ctrl_v: (S, nu) the hinges' target angles and velocities (``q``, ``v`` or ``target_lead`` ahead).
        frames: (S,) the reference time of each instant, in frames of the reference it came from.
        feedforward: (S, nu) scaled ``mj_inverse`` hinge torques of the reference, or None.
        root_acc: (S, 3) the balance's reference root acceleration (scaled, smoothed), or None.
        floor_acc: (S, 6) the root-through-floor's reference root acceleration (scaled, smoothed), or None.
    """

    q: np.ndarray
    v: np.ndarray
    ctrl: np.ndarray
    ctrl_v: np.ndarray
    frames: np.ndarray
    feedforward: np.ndarray | None
    root_acc: np.ndarray | None
    floor_acc: np.ndarray | None


def control_targets(humanoid: Humanoid, ref: Reference, config: TrackConfig, t_end: np.ndarray) -> Targets:
    """The controller's targets at the ends ``t_end`` (S,) of the physics steps, s of ``ref``'s time.

    Everything that needs the future (the hinges' ``target_lead``, the smoothed reference root
    acceleration of the balance and of the root through the floor, the feed-forward's accelerations)
    reads it from ``ref``: the whole clip when recording, the look-ahead window live (where the lead
    and the smoothing stop at the window's last frame).
    """
    F = ref.num_frames
    tgt_q, tgt_v = interpolate(ref, t_end)  # aim at where the reference is at the end of the step
    act_q, act_d = humanoid.actuated_qpos, humanoid.actuated_dof
    ctrl = tgt_q[:, act_q]
    ctrl_v = tgt_v[:, act_d]
    if config.target_lead > 0:  # the hinges aim ahead of the reference by their PD lag
        lq, lv = interpolate(ref, np.minimum(t_end + config.target_lead, (F - 1) / ref.fps))
        ctrl, ctrl_v = lq[:, act_q], lv[:, act_d]
    frames = t_end * ref.fps
    ff = None
    if config.feedforward:
        ffr = inverse_feedforward(humanoid, ref.qpos, ref.qvel, ref.qacc)
        ff = config.feedforward_scale * _lerp_frames(ffr, frames)[:, act_d]
    acc_ref = None
    if config.balance and config.balance_feedforward > 0:
        # the reference's root acceleration (smoothed), which the stance feet must produce
        from scipy.ndimage import gaussian_filter1d

        a = gaussian_filter1d(ref.qacc[:, 0:3], sigma=config.balance_feedforward_sigma, axis=0, mode="nearest")
        acc_ref = config.balance_feedforward * _lerp_frames(a, frames)
    floor_acc = reference_root_acc(ref.qacc, frames, config.contact) if config.contact_forces else None
    return Targets(q=tgt_q, v=tgt_v, ctrl=ctrl, ctrl_v=ctrl_v, frames=frames, feedforward=ff, root_acc=acc_ref,
                   floor_acc=floor_acc)


class ControlLaw:
    """The control of one instant: the actuators' targets, ``qfrc_applied`` (velocity damping,
    feed-forwards, the root's support and balance or its forces through the floor) and the assist.

    Args:
        humanoid: the model that is simulated.
        config: tracking and assist.
        kv: (nu,) the actuators' velocity gains, N m s/rad.
    """

    def __init__(self, humanoid: Humanoid, config: TrackConfig, kv: np.ndarray) -> None:
        model = humanoid.model
        self.h, self.config, self.kv = humanoid, config, kv
        self.vlim = config.target_velocity_limit * model.actuator_forcerange[:, 1]
        self.ankle = AnkleController(humanoid, max_correction=config.ankle_max_correction) \
            if config.ankle_world else None
        self.toe = AnkleController(humanoid, max_correction=config.toe_max_correction, joints=toe_joints(humanoid)) \
            if config.toe_world else None
        m = humanoid.mass
        g = float(np.linalg.norm(model.opt.gravity))
        scale = body_scale(m, humanoid.height)
        self.m, self.mg, self.inertia = m, m * g, body_inertia(m, humanoid.height)
        self.fmax = config.assist.max_force * m * g
        self.tmax = config.assist.max_torque * scale
        self.tbal = config.balance_max_torque * scale
        self.use_assist = not config.strict
        self.root_body = humanoid.body_ids[humanoid.root]
        self.jac = np.zeros((3, model.nv))
        self.jacr = np.zeros((3, model.nv))
        self.floor = root_through_floor(humanoid, config, self.tbal) if config.contact_forces else None
        #: the last instant's assist: a (6,) wrench (force, torque; world), or from the root through the floor
        #: the force, the body-frame torque and the root's rotation (9 floats, row-major) (:func:`frame_assist`)
        self.record: AssistRecord = np.zeros(FREE_DOFS)
        self.act = index_view(humanoid.actuated_dof)  # the hinges' dofs, a slice where contiguous
        self.applied_rows = np.zeros((1, model.nv))
        self._rows: list[np.ndarray] = []
        self._ctrl_rows: list[np.ndarray] = []
        self._all_hinges = isinstance(self.act, slice) and self.act == slice(FREE_DOFS, model.nv)
        self._data: mujoco.MjData | None = None

    def set_targets(self, targets: Targets) -> None:
        """Aim at ``targets`` from now on (instants indexed from 0 in :meth:`update`)."""
        config = self.config
        self.t = targets
        if self.ankle is not None:
            self.ankle_quats = self.ankle.reference_quats(targets.q)
        if self.toe is not None:
            self.toe_quats = self.toe.reference_quats(targets.q) if config.toe_plant_height is None else \
                planted_toe_quats(self.h, self.toe.bodies, targets.q, config.toe_plant_height, config.toe_plant_fade)
        if self.floor is not None and targets.floor_acc is not None:  # planned with this law's config: both or neither
            self.floor.set_block(targets.floor_acc, targets.q, targets.v)
        # the capped velocity targets of every instant of the block, once per block, and with the feed-forward
        # the first qfrc_applied of each instant (zero on the root), so an update starts from one row
        self.velocity_ff = np.clip(self.kv * targets.ctrl_v, -self.vlim, self.vlim) if config.target_velocity else None
        rows = np.zeros((targets.q.shape[0], self.h.model.nv))
        if self.velocity_ff is not None:
            rows[:, self.act] = self.velocity_ff
        if targets.feedforward is not None:
            rows[:, self.act] += targets.feedforward
        self.applied_rows = rows
        # the rows as a list of views: an update indexes a list, not an array
        self._rows, self._ctrl_rows = list(rows), list(targets.ctrl)

    def update(self, model: mujoco.MjModel, data: mujoco.MjData, step: int) -> None:
        """Write the control of the block's instant ``step`` into ``data.ctrl`` and ``data.qfrc_applied``."""
        config, t = self.config, self.t
        data.ctrl[:] = self._ctrl_rows[step]
        if self.ankle is not None:
            self.ankle.apply(model, data, data.ctrl, self.ankle_quats[step], t.q[step])
        if self.toe is not None:
            self.toe.apply(model, data, data.ctrl, self.toe_quats[step], t.q[step])
        if self.floor is not None:
            self._through_floor(self.floor, model, data, step)
            return
        applied = data.qfrc_applied
        applied[:] = self.applied_rows[step]  # the velocity targets and the feed-forward on the hinges
        if config.support or config.balance:
            self._support_and_balance(model, data, step)
        if self.use_assist:
            self.wrench = assist_wrench(data, t.q[step], t.v[step], self.m, self.inertia, config.assist,
                                        self.fmax, self.tmax)
            applied[0:3] += self.wrench[0:3]
            # free-joint rotational dofs take the torque in the body frame
            R = data.xmat[self.root_body].reshape(3, 3)
            applied[3:6] += R.T @ self.wrench[3:6]

    def reset(self) -> None:
        """Forget the assist of the last instant (a body put back at rest)."""
        self.wrench = np.zeros(FREE_DOFS)

    @property
    def wrench(self) -> np.ndarray:
        """(6,) the last instant's assist on the root: force (world) N, torque (world) N m."""
        rec = self.record
        if isinstance(rec, np.ndarray):
            return rec
        return frame_assist([rec], 1)

    @wrench.setter
    def wrench(self, value: np.ndarray) -> None:
        self.record = value

    def _through_floor(self, floor: RootThroughFloor, model: mujoco.MjModel, data: mujoco.MjData, step: int) -> None:
        """The root through the floor: ``qfrc_applied`` is the instant's first row (:meth:`set_targets`) plus
        the hinges' feed-forward, and on the root the residual as the capped assist
        (:func:`~artimo.sim.tracking.balance.capped_residual`'s numbers, its caps in floats)."""
        if data is not self._data:  # views of data's fixed buffers, made once
            self._data = data
            self._applied_root = data.qfrc_applied[0:FREE_DOFS]
            self._R33 = data.xmat[self.root_body].reshape(3, 3)
        tau, resid, R = floor.control_at(model, data, step)
        applied = data.qfrc_applied
        if self._all_hinges:  # every dof but the root's is a hinge: one sum, the root's entries set below
            np.add(self._rows[step], tau, out=applied)
            if not self.use_assist:
                self._applied_root[:] = 0.0
        else:
            applied[:] = self.applied_rows[step]
            applied[self.act] += tau[self.act]
        if self.use_assist:
            f0, f1, f2 = _capped(resid[0], resid[1], resid[2], self.fmax)
            t0, t1, t2 = _capped(resid[3], resid[4], resid[5], self.tmax)
            self._applied_root[:] = (f0, f1, f2, t0, t1, t2)  # the torque in the body frame
            # the assist as logged, its torque in the world, is made when it is read (wrench, frame_assist)
            self.record = (f0, f1, f2, t0, t1, t2, R)

    def _support_and_balance(self, model: mujoco.MjModel, data: mujoco.MjData, step: int) -> None:
        """The support feed-forward and the balance wrench through the stance legs, on the hinges."""
        config, t, w = self.config, self.t, self.wrench
        bal = balance_wrench(data, t.q[step], t.v[step], self.m, self.inertia, config, self.tbal) \
            if config.balance else None
        if bal is not None and t.root_acc is not None:
            bal[0:3] += self.m * t.root_acc[step]
        weight = min(self.mg, self.mg - w[2]) if config.support_clip else self.mg - w[2]
        tau = support_forces(model, data, self.h, self.jac, self.jacr, weight, bal,
                             config.support_scale if config.support else 0.0, config.toe_scale,
                             free_fall=config.flight_free_fall)
        data.qfrc_applied[self.h.actuated_dof] += tau[self.h.actuated_dof]
