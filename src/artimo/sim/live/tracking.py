"""Streaming tracking for the live loop: one reference frame in, ``substeps`` physics steps out.

:class:`HumanoidTracker` is the live face of the one tracker,
:class:`~artimo.sim.tracking.streaming.StreamingTracker`, that ``artimo record`` runs on whole clips: the
same control law and physics step, on a look-ahead window of the streamed reference (the source runs
``lookahead`` frames ahead of the body; :data:`artimo.sim.tracking.presets.LIVE_TRACK` by default, the root
through the floor). :class:`Op3Tracker` does the same for the OP3 with the whole-clip OP3 tracker's control
law (servo position targets with their lead interpolated per step, the ankle and hip strategy, the root
assist). Both own their ``MjData``: the viewer draws a copy.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.sim.constants import FREE_DOFS, ROOT_QUAT
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.humanoid.reference import motion_to_qpos
from artimo.sim.op3.tracking import Op3Controller, Op3PDConfig
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.streaming import StreamingTracker, blew_up, substeps_per_frame

__all__ = ["FrameResult", "HumanoidTracker", "Op3Tracker", "pose_to_qpos"]

log = logging.getLogger(__name__)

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
        config: the tracking settings (None: :class:`~artimo.sim.tracking.config.TrackConfig` defaults).
        fps: the reference rate; must divide the physics rate.
        lookahead: frames the source runs ahead of the body (the body follows a command this many frames
            later; the targets' lead and the reference accelerations see this far ahead).
    """

    def __init__(self, humanoid: Humanoid, config: TrackConfig | None = None, fps: float = 30.0,
                 lookahead: int = 0) -> None:
        config = TrackConfig() if config is None else config
        try:
            self.tracker = StreamingTracker(humanoid, config, fps, lookahead=lookahead)
        except SimulationError as exc:
            raise SimulationError(f"the live rate: {exc}") from exc
        t = self.tracker
        self.config, self.fps, self.substeps, self.lookahead = config, float(fps), t.substeps, t.lookahead
        self.humanoid, self.model, self.physics_step = t.humanoid, t.model, t.physics_step
        self.mass = humanoid.mass
        self.g = float(np.linalg.norm(self.model.opt.gravity))

    @property
    def data(self) -> mujoco.MjData:
        """The simulated state."""
        return self.tracker.data

    @property
    def reference(self) -> np.ndarray:
        """(nq,) the reference pose the body is at now (``lookahead`` frames behind :attr:`newest`)."""
        return self.tracker.reference

    @property
    def reference_velocity(self) -> np.ndarray:
        """(nv,) the tracked reference's velocity."""
        return self.tracker.reference_velocity

    @property
    def newest(self) -> np.ndarray:
        """(nq,) the newest pose the source gave (the next one is made continuous with it)."""
        return self.tracker.newest

    @property
    def weight(self) -> float:
        return self.mass * self.g

    @property
    def assist_cap_bw(self) -> float:
        """The root assist's force cap in body weights (0 in strict mode)."""
        return 0.0 if self.config.strict else self.config.assist.max_force

    def reset(self, qpos: np.ndarray) -> float:
        """Put the body at reference ``qpos`` (nq,), at rest, on the floor; returns the metres it was lifted.
        The body stands on it for the next ``lookahead`` frames."""
        return self.tracker.start(qpos)

    def step(self, target: np.ndarray) -> FrameResult:
        """Push the source's next pose ``target`` (nq,) and track one frame of physics towards the
        reference ``lookahead`` frames behind it."""
        self.tracker.push(target)
        r = self.tracker.advance()
        if r.diverged:
            log.debug("the simulation diverged; the body is put back on the reference")
            self.reset(self.tracker.reference)
        return FrameResult(assist=r.assist, assist_bw=float(np.linalg.norm(r.assist[0:3]) / self.weight),
                           diverged=r.diverged)


class Op3Tracker:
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
        try:
            self.substeps = substeps_per_frame(model, fps)
        except SimulationError as exc:
            raise SimulationError(f"the live rate on the OP3: {exc}") from exc
        self.fps = float(fps)
        self.mass = self.law.mass
        self.g = float(np.linalg.norm(model.opt.gravity))
        self._v = np.zeros(model.nv)
        self.reference = np.zeros(model.nq)
        self.reference_velocity = np.zeros(model.nv)
        self._previous_velocity: np.ndarray | None = None

    #: the OP3 tracks the newest frame (its servo lead stands in for the look-ahead)
    lookahead: int = 0
    #: m/s; a faster root is a numerical blow-up: the body is put back on the reference
    max_root_speed: float = 20.0

    @property
    def assist_cap_bw(self) -> float:
        return 0.0 if self.op3_config.strict else self.op3_config.assist.max_force

    @property
    def weight(self) -> float:
        return self.mass * self.g

    @property
    def newest(self) -> np.ndarray:
        """(nq,) the newest pose (the tracked one: no look-ahead)."""
        return self.reference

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

    def _finish(self, assist: np.ndarray, target: np.ndarray) -> FrameResult:
        diverged = blew_up(self.data, self.max_root_speed)
        if diverged:
            log.debug("the simulation diverged; the body is put back on the reference")
            self.reset(target)
        return FrameResult(assist=assist, assist_bw=float(np.linalg.norm(assist[0:3]) / self.weight),
                           diverged=diverged)
