"""PD tracking of a reference at 480 Hz with a bounded root assist.

The physics runs at ``1 / HumanoidConfig.timestep`` (480 Hz: 16 steps per 30 fps frame); the
controller (actuator targets, assist, feed-forward) runs every ``control_decimation`` physics steps,
on the reference interpolated at that instant (lerp hinges, slerp the root). The position actuators
do the joint PD. The *assist* is a residual wrench on the root (residual force control, Yuan & Kitani
2020): a PD on the root pose error, written to ``qfrc_applied[:6]``, capped in force (a fraction of
body weight) and torque; ``strict`` sets it to zero. Its size is logged every frame, because above
roughly 0.3 body weight a clip is no longer honestly physically filtered. With ``contact_forces``
(recorded clips, :data:`~artimo.sim.tracking.presets.RECORD_TRACK`) the root's PD becomes a desired
acceleration that the floor produces first (:mod:`artimo.sim.tracking.contact_forces`): the assist is only the
residual it cannot.

Optional ``feedforward`` adds the hinge torques of ``mj_inverse`` on the reference (with its contacts)
to ``qfrc_applied[6:]``.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.sim.constants import FREE_DOFS, body_inertia, body_scale
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.humanoid.reference import Reference, body_summary, interpolate
from artimo.sim.tracking.ankle import AnkleController, toe_joints
from artimo.sim.tracking.balance import (
    assist_wrench,
    balance_wrench,
    capped_residual,
    inverse_feedforward,
    support_forces,
)
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.contact_forces import RootThroughFloor
from artimo.sim.tracking.frame_log import FrameLog
from artimo.sim.tracking.physics_step import PhysicsStep
from artimo.sim.tracking.result import TrackResult
from artimo.sim.tracking.solver_damping import index_view
from artimo.sim.tracking.toe_plant import planted_toe_quats

__all__ = ["root_through_floor", "track"]

log = logging.getLogger(__name__)

_BAD = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)


def root_through_floor(humanoid: Humanoid, ref_qacc: np.ndarray, frames: np.ndarray, config: TrackConfig,
                       torque_cap: float) -> RootThroughFloor:
    """The root-through-floor controller with ``config``'s balance gains (``balance_vertical`` times them
    for the height), its contact settings, toe factor and flight mode.

    Args:
        ref_qacc: (F, nv) reference accelerations per frame.
        frames: (S,) the reference time, in frames, of every control instant.
        torque_cap: cap on the residual torque through the stance legs, N m.
    """
    v = config.balance_vertical
    return RootThroughFloor(
        humanoid, ref_qacc, frames, config.contact,
        kp=config.balance_kp * np.array([1.0, 1.0, v]), kd=config.balance_kd * np.array([1.0, 1.0, v]),
        kp_rot=config.balance_kp_rot, kd_rot=config.balance_kd_rot, torque_cap=torque_cap,
        toe_scale=config.toe_scale, free_fall=config.flight_free_fall)


def track(
    humanoid: Humanoid,
    ref: Reference,
    config: TrackConfig = TrackConfig(),
    *,
    on_frame: Callable[[int], None] | None = None,
) -> TrackResult:
    """Simulate the humanoid tracking ``ref`` from its first frame.

    Args:
        humanoid: the model.
        ref: the grounded reference (its fps must divide the physics rate).
        config: tracking and assist.
        on_frame: called after each recorded frame with its index (progress bars, tests).

    Raises:
        SimulationError: a frame rate that does not divide the physics rate, or a contact-solve correction
            the integrator cannot take (:class:`~artimo.sim.tracking.physics_step.PhysicsStep`). A diverged
            simulation does not raise: it is logged, the last good state is held and
            ``TrackResult.diverged_frame`` says where.
    """
    sub = _substeps(humanoid.model, ref)
    dt = float(humanoid.model.opt.timestep)
    F = ref.num_frames
    kv = humanoid.model.actuator_biasprm[:, 2].copy() * -1.0
    physics_step = PhysicsStep(humanoid.model, velocity_product=config.contact_velocity_product,
                               solver_damping=config.solver_damping)
    if physics_step.model is not humanoid.model:  # solver damping simulates a copy (kv was read above)
        humanoid = dataclasses.replace(humanoid, model=physics_step.model)
    model = humanoid.model
    data = mujoco.MjData(model)
    targets = _targets(humanoid, ref, config, np.arange((F - 1) * sub) * dt + dt)  # the simulated model's
    control = _Control(humanoid, ref, config, targets, kv)
    frames = FrameLog(humanoid, F, physics_step)
    _start(humanoid, ref, data)
    frames.record(data, 0)
    dec = max(1, int(config.control_decimation))
    acc = np.zeros(FREE_DOFS)
    t0 = time.perf_counter()
    step = 0
    diverged = None
    for f in range(1, F):
        acc[:] = 0.0
        for _ in range(sub):
            if step % dec == 0:
                control.update(model, data, step)
            physics_step(data)
            acc += control.wrench
            step += 1
        if _blew_up(data):
            # MuJoCo reset the state after a numerical blow-up (it happens after a fall): keep the
            # last good state for the remaining frames, report where, and stop stepping.
            diverged = f
            log.warning("the simulation diverged at frame %d (t = %.2f s); holding the last good state", f,
                        f / ref.fps)
            frames.hold_from(f)
            if on_frame is not None:
                for k in range(f, F):
                    on_frame(k)
            break
        frames.assist[f] = acc / sub
        frames.record(data, f)
        if on_frame is not None:
            on_frame(f)
    wall = time.perf_counter() - t0
    return frames.result(sim_time=step * dt, wall_time=wall, physics_steps=step, diverged_frame=diverged)


def _substeps(model: mujoco.MjModel, ref: Reference) -> int:
    """Physics steps per reference frame.

    Raises:
        SimulationError: the reference's frame rate does not divide the physics rate.
    """
    dt = float(model.opt.timestep)
    sub = round(1.0 / (dt * ref.fps))
    if sub < 1 or abs(sub * dt * ref.fps - 1.0) > 1e-4:
        raise SimulationError(
            f"the reference at {ref.fps} fps does not divide the physics rate {1 / dt:.1f} Hz; resample it"
        )
    return sub


def _start(humanoid: Humanoid, ref: Reference, data: mujoco.MjData) -> None:
    """Put ``data`` in the reference's first state, lifted out of the floor if it starts in it."""
    data.qpos[:] = ref.qpos[0]
    data.qvel[:] = ref.qvel[0]
    _, _, lowest = body_summary(humanoid, ref.qpos[:1])
    if lowest[0] < 0:  # start on the floor, not in it (a penetrating start kicks the body up)
        data.qpos[2] -= lowest[0]
    mujoco.mj_forward(humanoid.model, data)


def _blew_up(data: mujoco.MjData) -> bool:
    """Whether MuJoCo flagged a bad acceleration, velocity or position, or the state is not finite."""
    bad = sum(int(data.warning[w].number) for w in _BAD)
    return bool(bad or not np.all(np.isfinite(data.qpos)))


def _lerp_frames(table: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Rows of ``table`` (F, n), one per frame, linearly interpolated at fractional ``frames`` (S,): (S, n)."""
    F = table.shape[0]
    x = np.clip(frames, 0, F - 1)
    i0 = np.minimum(np.floor(x).astype(int), F - 2)
    a = (x - i0)[:, None]
    return (1 - a) * table[i0] + a * table[i0 + 1]


@dataclass(frozen=True)
class _Targets:
    """What the controller aims at, one row per control instant (S of them).

    Attributes:
        q, v: (S, nq), (S, nv) the reference state at the end of each physics step.
        ctrl, ctrl_v: (S, nu) the hinges' target angles and velocities (``q``, ``v`` or ``target_lead`` ahead).
        frames: (S,) the reference time of each instant, in frames.
        feedforward: (S, nu) scaled ``mj_inverse`` hinge torques of the reference, or None.
        root_acc: (S, 3) the balance's reference root acceleration (scaled, smoothed), or None.
    """

    q: np.ndarray
    v: np.ndarray
    ctrl: np.ndarray
    ctrl_v: np.ndarray
    frames: np.ndarray
    feedforward: np.ndarray | None
    root_acc: np.ndarray | None


def _targets(humanoid: Humanoid, ref: Reference, config: TrackConfig, t_end: np.ndarray) -> _Targets:
    """The controller's targets at the ends ``t_end`` (S,) of the physics steps, s."""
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
    return _Targets(q=tgt_q, v=tgt_v, ctrl=ctrl, ctrl_v=ctrl_v, frames=frames, feedforward=ff, root_acc=acc_ref)


class _Control:
    """One control update of :func:`track`: the actuators' targets, ``qfrc_applied`` (velocity damping,
    feed-forwards, the root's support and balance or its forces through the floor) and the assist.

    Args:
        humanoid: the model that is simulated.
        ref: the reference.
        config: tracking and assist.
        targets: the targets per control instant.
        kv: (nu,) the actuators' velocity gains, N m s/rad.
    """

    def __init__(self, humanoid: Humanoid, ref: Reference, config: TrackConfig, targets: _Targets,
                 kv: np.ndarray) -> None:
        model = humanoid.model
        self.h, self.config, self.t, self.kv = humanoid, config, targets, kv
        self.vlim = config.target_velocity_limit * model.actuator_forcerange[:, 1]
        self.ankle = None
        if config.ankle_world:
            self.ankle = AnkleController(humanoid, max_correction=config.ankle_max_correction)
            self.ankle_quats = self.ankle.reference_quats(targets.q)
        self.toe = None
        if config.toe_world:
            self.toe = AnkleController(humanoid, max_correction=config.toe_max_correction, joints=toe_joints(humanoid))
            self.toe_quats = self.toe.reference_quats(targets.q) if config.toe_plant_height is None else \
                planted_toe_quats(humanoid, self.toe.bodies, targets.q, config.toe_plant_height, config.toe_plant_fade)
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
        self.floor = None
        if config.contact_forces:
            self.floor = root_through_floor(humanoid, ref.qacc, targets.frames, config, self.tbal)
        self.wrench = np.zeros(FREE_DOFS)  # the assist on the root: force (world) N, torque (world) N m
        # per-clip invariants: the hinges' dofs as a slice where they are contiguous (they are on the
        # built humanoid), and the capped velocity targets of every instant (the same clip, once per clip)
        self.act = index_view(humanoid.actuated_dof)
        self.velocity_ff = np.clip(kv * targets.ctrl_v, -self.vlim, self.vlim) if config.target_velocity else None

    def update(self, model: mujoco.MjModel, data: mujoco.MjData, step: int) -> None:
        """Write the control of instant ``step`` into ``data.ctrl`` and ``data.qfrc_applied``."""
        config, t, act_d = self.config, self.t, self.act
        data.ctrl[:] = t.ctrl[step]
        if self.ankle is not None:
            self.ankle.apply(model, data, data.ctrl, self.ankle_quats[step], t.q[step])
        if self.toe is not None:
            self.toe.apply(model, data, data.ctrl, self.toe_quats[step], t.q[step])
        applied = data.qfrc_applied
        applied[:] = 0.0
        if self.velocity_ff is not None:
            applied[act_d] = self.velocity_ff[step]
        if t.feedforward is not None:
            applied[act_d] += t.feedforward[step]
        if self.floor is not None:
            self._through_floor(self.floor, model, data, step)
        elif config.support or config.balance:
            self._support_and_balance(model, data, step)
        if self.use_assist and self.floor is None:
            self.wrench = assist_wrench(data, t.q[step], t.v[step], self.m, self.inertia, config.assist,
                                        self.fmax, self.tmax)
            applied[0:3] += self.wrench[0:3]
            # free-joint rotational dofs take the torque in the body frame
            R = data.xmat[self.root_body].reshape(3, 3)
            applied[3:6] += R.T @ self.wrench[3:6]

    def _through_floor(self, floor: RootThroughFloor, model: mujoco.MjModel, data: mujoco.MjData, step: int) -> None:
        """The root through the floor: the hinges' feed-forward, and the residual as the capped assist."""
        applied = data.qfrc_applied
        tau, resid = floor.control(model, data, step, self.t.q[step], self.t.v[step])
        applied[self.act] += tau[self.act]
        if self.use_assist:
            wrench = capped_residual(resid, self.fmax, self.tmax, data.xmat[self.root_body].reshape(3, 3))
            applied[0:3] += wrench[0:3]
            applied[3:6] += wrench[6:9]
            self.wrench = wrench[:FREE_DOFS]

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
