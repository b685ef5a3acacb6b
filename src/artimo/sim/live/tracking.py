"""Streaming PD tracking for the live loop: one reference frame in, ``substeps`` physics steps out.

:func:`artimo.sim.tracking.tracker.track` needs the whole clip; ``artimo play`` gets its reference one frame
at a time. :class:`HumanoidTracker` runs the same control law per physics step (position-actuator
PD on the hinges, reference velocities through the damping, and either the root through the floor of
:mod:`artimo.sim.tracking.contact_forces` with the reference root's last acceleration, as in
:data:`artimo.sim.tracking.presets.LIVE_TRACK`, or the virtual-model support and balance through the stance
legs from :mod:`artimo.sim.tracking.balance`; the capped root assist either way), aiming,
within each 30 fps frame, at the reference interpolated from the previous frame to the new one
(lerp hinges, nlerp the root). :class:`Op3Tracker` does the same for the OP3 with the whole-clip OP3
tracker's control law (servo position targets with their lead interpolated per step, the ankle and
hip strategy, the root assist). Both own their ``MjData``: the viewer draws a copy.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.sim.constants import FREE_DOFS, ROOT_QUAT, body_inertia, body_scale
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.humanoid.reference import body_summary, motion_to_qpos
from artimo.sim.op3.tracking import Op3Controller, Op3PDConfig
from artimo.sim.tracking.balance import assist_wrench, balance_wrench, capped_residual, support_forces
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.physics_step import PhysicsStep
from artimo.sim.tracking.tracker import root_through_floor

__all__ = ["FrameResult", "HumanoidTracker", "Op3Tracker", "pose_to_qpos"]

log = logging.getLogger(__name__)

_BAD = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)


@dataclass
class FrameResult:
    """What one frame of tracking did.

    Attributes:
        assist: (6,) mean root assist over the frame: force (world, z-up, N), torque (N m).
        assist_bw: |force| in body weights.
        diverged: MuJoCo's state blew up during the frame (the tracker was reset to the reference).
    """

    assist: np.ndarray
    assist_bw: float
    diverged: bool


def pose_to_qpos(humanoid: Humanoid, rotations: np.ndarray, translations: np.ndarray,
                 previous: np.ndarray | None) -> np.ndarray:
    """One skeleton pose, (J, 4) wxyz and (J, 3) m, to humanoid qpos (nq,), continuous with ``previous``.

    Hinge angles are unwrapped against the previous frame (PD targets never jump by 2 pi) and the
    root quaternion keeps the previous sign (for interpolation).
    """
    q = motion_to_qpos(humanoid, rotations[None], translations[None], unwrap=False)[0]
    if previous is not None:
        h = slice(7, None)
        q[h] = previous[h] + np.remainder(q[h] - previous[h] + np.pi, 2 * np.pi) - np.pi
        if q[ROOT_QUAT] @ previous[ROOT_QUAT] < 0:
            q[ROOT_QUAT] = -q[ROOT_QUAT]
    return q


def _interpolate(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    q = (1.0 - a) * q0 + a * q1
    quat = q[ROOT_QUAT]
    q[ROOT_QUAT] = quat / np.linalg.norm(quat)
    return q


class HumanoidTracker:
    """Streaming tracking of the skeleton humanoid (see the module docstring).

    Args:
        humanoid: the model (480 Hz physics).
        config: the tracking settings of :class:`~artimo.sim.tracking.tracker.TrackConfig` (None: defaults;
            ``feedforward`` and ``balance_feedforward`` need the whole clip and are ignored here).
        fps: the reference rate; must divide the physics rate.
    """

    #: m/s; a faster root is a numerical blow-up: the body is put back on the reference
    max_root_speed: float = 20.0

    def __init__(self, humanoid: Humanoid, config: TrackConfig | None = None, fps: float = 30.0) -> None:
        config = TrackConfig() if config is None else config
        model = humanoid.model
        self.humanoid, self.config, self.model = humanoid, config, model
        self.data = mujoco.MjData(model)
        dt = float(model.opt.timestep)
        self.substeps = round(1.0 / (dt * fps))
        if self.substeps < 1 or abs(self.substeps * dt * fps - 1.0) > 1e-4:
            raise SimulationError(f"the live rate {fps} fps does not divide the physics rate {1 / dt:.1f} Hz")
        self.fps = float(fps)
        self.mass = humanoid.mass
        self.g = float(np.linalg.norm(model.opt.gravity))
        scale = body_scale(self.mass, humanoid.height)
        self.inertia = body_inertia(self.mass, humanoid.height)
        ac = config.assist
        self.fmax, self.tmax = ac.max_force * self.mass * self.g, ac.max_torque * scale
        self.tbal = config.balance_max_torque * scale
        self.kv = -model.actuator_biasprm[:, 2].copy()
        self.vlim = config.target_velocity_limit * model.actuator_forcerange[:, 1]
        self.physics_step = PhysicsStep(model, velocity_product=config.contact_velocity_product,
                                    solver_damping=config.solver_damping)
        if self.physics_step.model is not model:  # solver damping simulates a copy (kv was read above)
            humanoid = dataclasses.replace(humanoid, model=self.physics_step.model)
            model = humanoid.model
            self.humanoid, self.model, self.data = humanoid, model, mujoco.MjData(model)
        self._jac, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self._v = np.zeros(model.nv)
        self.reference = np.zeros(model.nq)
        self.reference_velocity = np.zeros(model.nv)
        self._wrench = np.zeros(6)
        self._floor = None
        if config.contact_forces:  # the root through the floor, on the reference's last root acceleration
            self._floor = root_through_floor(humanoid, np.zeros((2, model.nv)), np.zeros(self.substeps), config,
                                             self.tbal)

    @property
    def weight(self) -> float:
        return self.mass * self.g

    @property
    def assist_cap_bw(self) -> float:
        """The root assist's force cap in body weights (0 in strict mode)."""
        return 0.0 if self.config.strict else self.config.assist.max_force

    def reset(self, qpos: np.ndarray) -> float:
        """Put the body at reference ``qpos`` (nq,), at rest, on the floor; returns the metres it was lifted."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        _, _, lowest = body_summary(self.humanoid, np.asarray(qpos)[None])
        lift = max(0.0, -float(lowest[0]))
        d.qpos[2] += lift
        mujoco.mj_forward(self.model, d)
        self.reference = d.qpos.copy()
        self.reference_velocity[:] = 0.0
        self._wrench[:] = 0.0
        return lift

    def step(self, target: np.ndarray) -> FrameResult:
        """Track from the previous reference frame to ``target`` (nq,) over one frame of physics."""
        model, d, cfg, h = self.model, self.data, self.config, self.humanoid
        q0 = self.reference
        mujoco.mj_differentiatePos(model, self._v, 1.0 / self.fps, q0, target)
        v_ref = self._v.copy()
        if self._floor is not None:  # the reference root's acceleration over the last frame
            a = (v_ref[:FREE_DOFS] - self.reference_velocity[:FREE_DOFS]) * self.fps
            self._floor.root_acc[:] = cfg.contact.reference_acc * a
        act_q, act_d = h.actuated_qpos, h.actuated_dof
        use_assist = not cfg.strict
        acc = np.zeros(6)
        wrench = self._wrench
        for k in range(self.substeps):
            q_ref = _interpolate(q0, target, (k + 1) / self.substeps)
            d.ctrl[:] = q_ref[act_q]
            applied = d.qfrc_applied
            applied[:] = 0.0
            if cfg.target_velocity:
                applied[act_d] = np.clip(self.kv * v_ref[act_d], -self.vlim, self.vlim)
            if self._floor is not None:
                tau, resid = self._floor.control(model, d, k, q_ref, v_ref)
                applied[act_d] += tau[act_d]
                if use_assist:
                    R = d.xmat[h.body_ids[h.root]].reshape(3, 3)
                    w9 = capped_residual(resid, self.fmax, self.tmax, R)
                    applied[0:3] += w9[0:3]
                    applied[3:6] += w9[6:9]
                    wrench = w9[:FREE_DOFS]
            elif cfg.support or cfg.balance:
                bal = balance_wrench(d, q_ref, v_ref, self.mass, self.inertia, cfg, self.tbal) if cfg.balance else None
                tau = support_forces(model, d, h, self._jac, self._jacr, self.weight - wrench[2], bal,
                                     cfg.support_scale if cfg.support else 0.0, cfg.toe_scale)
                applied[act_d] += tau[act_d]
            if use_assist and self._floor is None:
                wrench = assist_wrench(d, q_ref, v_ref, self.mass, self.inertia, cfg.assist, self.fmax, self.tmax)
                applied[0:3] += wrench[0:3]
                R = d.xmat[h.body_ids[h.root]].reshape(3, 3)
                applied[3:6] += R.T @ wrench[3:6]
            self.physics_step(d)
            acc += wrench
        self._wrench = wrench
        self.reference, self.reference_velocity = target.copy(), v_ref
        return self._finish(acc / self.substeps, target)

    def _finish(self, assist: np.ndarray, target: np.ndarray) -> FrameResult:
        bad = sum(int(self.data.warning[w].number) for w in _BAD)
        # a blow-up MuJoCo does not flag: the root flying off (no body moves at 20 m/s here)
        diverged = bool(bad) or not np.all(np.isfinite(self.data.qpos)) or \
            float(np.linalg.norm(self.data.qvel[0:3])) > self.max_root_speed
        if diverged:
            log.debug("the simulation diverged; the body is put back on the reference")
            self.reset(target)
        return FrameResult(assist=assist, assist_bw=float(np.linalg.norm(assist[0:3]) / self.weight),
                           diverged=diverged)


class Op3Tracker(HumanoidTracker):
    """Streaming tracking of the OP3 with the whole-clip tracker's control law
    (:class:`artimo.sim.op3.tracking.Op3Controller`: ankle and hip strategy, the capped root assist).

    Each frame the servo commands go linearly from the previous reference's angles to the new ones,
    plus the "lead" of :func:`artimo.sim.op3.clip.servo_commands` (``(damping qdot + armature qddot) / kp``:
    it cancels the servo's lag; the velocity is the frame's, the acceleration its change from the
    previous frame's). Without the lead the servos trail the reference and the OP3 falls on real walks.

    Args:
        model: the OP3 model (:func:`artimo.sim.op3.model.build_op3_model`).
        joint_qpos: (20,) qpos address of each servo's joint, in actuator order.
        joint_dof: (20,) qvel address of each servo's joint, in actuator order.
        config: gains, assist (its size is in every :class:`FrameResult`) and strictness.
        fps: the reference rate.
        lead: add the lead to the commands.
    """

    def __init__(self, model: mujoco.MjModel, joint_qpos: np.ndarray, joint_dof: np.ndarray,
                 config: Op3PDConfig | None = None, fps: float = 30.0, lead: bool = True) -> None:
        self.model = model
        self.op3_config = Op3PDConfig() if config is None else config
        self.law = Op3Controller(model, self.op3_config)
        self.joint_qpos, self.joint_dof = np.asarray(joint_qpos), np.asarray(joint_dof)
        kp = model.actuator_gainprm[:, 0]
        self._lead_v = model.dof_damping[self.joint_dof] / kp if lead else np.zeros(model.nu)
        self._lead_a = model.dof_armature[self.joint_dof] / kp if lead else np.zeros(model.nu)
        self.data = mujoco.MjData(model)
        dt = float(model.opt.timestep)
        self.substeps = round(1.0 / (dt * fps))
        if self.substeps < 1 or abs(self.substeps * dt * fps - 1.0) > 1e-4:
            raise SimulationError(f"the live rate {fps} fps does not divide the OP3 physics rate {1 / dt:.1f} Hz")
        self.fps = float(fps)
        self.mass = self.law.mass
        self.g = float(np.linalg.norm(model.opt.gravity))
        self._v = np.zeros(model.nv)
        self.reference = np.zeros(model.nq)
        self.reference_velocity = np.zeros(model.nv)
        self._previous_velocity: np.ndarray | None = None

    @property
    def assist_cap_bw(self) -> float:
        return 0.0 if self.op3_config.strict else self.op3_config.assist.max_force

    def reset(self, qpos: np.ndarray) -> float:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        mujoco.mj_forward(self.model, d)
        self.reference = d.qpos.copy()
        self.reference_velocity[:] = 0.0
        self._previous_velocity = None
        return 0.0

    def step(self, target: np.ndarray) -> FrameResult:
        model, d = self.model, self.data
        q0 = self.reference
        mujoco.mj_differentiatePos(model, self._v, 1.0 / self.fps, q0, target)
        v_ref = self._v.copy()
        dof = self.joint_dof
        a_ref = np.zeros(model.nu) if self._previous_velocity is None else \
            (v_ref[dof] - self._previous_velocity[dof]) * self.fps
        lead = self._lead_v * v_ref[dof] + self._lead_a * a_ref
        acc = np.zeros(6)
        for k in range(self.substeps):
            q_ref = _interpolate(q0, target, (k + 1) / self.substeps)
            acc += self.law.apply(d, q_ref[self.joint_qpos] + lead, q_ref[0:3], q_ref[ROOT_QUAT], v_ref[:FREE_DOFS])
            mujoco.mj_step(model, d)
        self.reference, self.reference_velocity = target.copy(), v_ref
        self._previous_velocity = v_ref
        return self._finish(acc / self.substeps, target)
