"""PD tracking of a retargeted OP3 motion at 480 Hz, with a bounded root assist as the skeleton
humanoid's (:mod:`artimo.sim.tracking.tracker`), kept small and servo-honest.

The 20 position servos (kp 21.1 Nm/rad, +-5 Nm) receive the commands interpolated linearly to every
physics step, with an ankle and hip strategy against the base's tilt; nothing else acts on the
joints, so every joint torque respects the servo limit. The *assist* is a PD wrench on the base pose
error (force capped at ``max_force`` body weights, torque at ``max_torque``), written to
``qfrc_applied[:6]`` and logged per frame; ``strict`` turns it off. :class:`Op3Controller` is that
control law for one physics step, shared by the whole-clip tracker (:func:`track_op3_reference`)
and the live one (:class:`artimo.sim.live.tracking.Op3Tracker`).

A separate module from the skeleton tracker because that one adds joint torques outside the actuators
(support and balance feed-forward) that a servo robot cannot produce, and because its humanoid type
describes a BVH skeleton. The assist law is the same; its gains are the OP3's own (soft on position,
see :class:`Op3AssistConfig`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from artimo.errors import SimulationError, check_shape
from artimo.sim.constants import REFERENCE_HEIGHT, REFERENCE_MASS, ROOT_QUAT, body_inertia
from artimo.sim.tracking.rotation_error import quat_error

__all__ = ["LIVE_OP3", "Op3AssistConfig", "Op3Controller", "Op3PDConfig", "Op3Tracking", "track_op3_reference"]


@dataclass(frozen=True)
class Op3AssistConfig:
    """The root assist: a PD wrench on the base pose error.

    Soft on position and stiff on orientation: a stiff position term (the usual 100 s^-2,
    ``docs/references.md#root-assist``) forces the base along the scaled human's path, whose zero-moment
    point leaves the OP3's soles at foot changes, so the capped wrench saturates and the body tips over
    it; the stiffer orientation term keeps the trunk up. Measured: ``docs/tuning.md#op3-assist``.

    Attributes:
        kp, kd: position gains, s^-2 and s^-1 (times the mass).
        kp_rot, kd_rot: orientation gains, s^-2 and s^-1 (times ``m (0.2 h / 1.7)^2``, h = 0.5 m).
        max_force: cap on the force, in body weights.
        max_torque: cap on the torque, N m (50 N m for 70 kg and 1.7 m, scaled by mass x height).
    """

    kp: float = 3.0
    kd: float = 3.5
    kp_rot: float = 300.0
    kd_rot: float = 35.0
    max_force: float = 0.3
    max_torque: float = 50.0 * (3.08 / REFERENCE_MASS) * (0.5 / REFERENCE_HEIGHT)


@dataclass(frozen=True)
class Op3PDConfig:
    """Tracking of the OP3.

    Attributes:
        assist: the root assist.
        strict: PD alone (no assist).
        height: m, body height used to scale the assist inertia.
        ankle_gain: rad/rad, ankle strategy: the ankle roll and pitch commands move against the
            base's roll and pitch error (in the base frame), as a gyro-stabilised servo robot does.
        ankle_damping: s, the same on the base's angular velocity error.
        hip_gain: rad/rad, the same on the hip roll and pitch commands.
        swing_hip_gain: rad/rad, instead of ``hip_gain`` on the hip roll and pitch of a leg whose foot is
            off the floor (0: off, ``hip_gain`` on both legs). The live loop's -0.5 (:data:`LIVE_OP3`): the
            swinging hip turns with the base's tilt error, not against it; measured in
            ``docs/tuning.md#op3-speed-cap`` (+1 and +1.5 fell more).
    """

    assist: Op3AssistConfig = field(default_factory=Op3AssistConfig)
    strict: bool = False
    height: float = 0.5
    ankle_gain: float = 0.3
    ankle_damping: float = 0.05
    hip_gain: float = 0.3
    swing_hip_gain: float = 0.0


#: the live loop's OP3 tracking (``LiveConfig.op3``): the swinging hip's gain -0.5 (``docs/tuning.md#op3-speed-cap``);
#: ``artimo record --robot op3`` keeps :class:`Op3PDConfig`'s defaults
LIVE_OP3 = Op3PDConfig(swing_hip_gain=-0.5)


@dataclass
class Op3Tracking:
    """The simulated clip, one row per reference frame.

    Attributes:
        qpos: (F, nq). qvel: (F, nv).
        assist: (F, 6) mean base wrench over the frame: force (world, N), torque (world, N m).
        contacts: (F, 2) bool, left and right sole touching the floor at the end of the frame.
        actuator_force: (F, 20) N m. saturated: (F,) share of servos at their torque limit.
        sim_time, wall_time: s. physics_steps: mj_step calls.
        diverged_frame: the first frame whose positions became non-finite (a blown-up simulation; from it
            on every row repeats the last finite state, the assist and forces are zero), or None.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    assist: np.ndarray
    contacts: np.ndarray
    actuator_force: np.ndarray
    saturated: np.ndarray
    sim_time: float
    wall_time: float
    physics_steps: int
    diverged_frame: int | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time / max(self.wall_time, 1e-9)


def _matrix(quat: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


class Op3Controller:
    """The OP3's control law for one physics step, shared by the whole-clip tracker
    (:func:`track_op3_reference`) and the live one (:class:`artimo.sim.live.tracking.Op3Tracker`).

    The servo commands get the ankle and hip strategy (the legs turn against the base's roll and pitch
    error, in the base frame) and are clipped to the joint ranges; unless ``strict``, the capped root
    assist (a PD wrench on the base pose error) goes to ``qfrc_applied[:6]``.

    Args:
        model: the OP3 model (:func:`artimo.sim.op3.model.build_op3_model`).
        config: gains, assist and strictness.
    """

    def __init__(self, model: mujoco.MjModel, config: Op3PDConfig = Op3PDConfig()) -> None:
        self.model, self.config = model, config
        self.mass = float(np.sum(model.body_mass))
        self.weight = self.mass * float(np.linalg.norm(model.opt.gravity))
        self.inertia = body_inertia(self.mass, config.height)
        self.fmax, self.tmax = config.assist.max_force * self.weight, config.assist.max_torque
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu)]
        self._ank_roll = [names.index(f"{s}_ank_roll") for s in ("l", "r")]
        self._ank_pitch = [names.index(f"{s}_ank_pitch") for s in ("l", "r")]
        self._hip_roll = [names.index(f"{s}_hip_roll") for s in ("l", "r")]
        self._hip_pitch = [names.index(f"{s}_hip_pitch") for s in ("l", "r")]
        self.lo, self.hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
        self._feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_ank_roll_link_geom") for s in ("l", "r")]
        c = config
        self._stabilise = c.ankle_gain != 0.0 or c.ankle_damping != 0.0 or c.hip_gain != 0.0

    def _on_floor(self, data: mujoco.MjData) -> np.ndarray:
        """(2,) bool: the left and right sole touch something (the floor: the links collide with it only)."""
        geoms = {int(data.contact[i].geom1) for i in range(data.ncon)} | {int(data.contact[i].geom2)
                                                                         for i in range(data.ncon)}
        return np.array([f in geoms for f in self._feet])

    def apply(self, data: mujoco.MjData, command: np.ndarray, p_ref: np.ndarray, q_ref: np.ndarray,
              v_ref: np.ndarray) -> np.ndarray:
        """Set ``data.ctrl`` and ``data.qfrc_applied`` for the next ``mj_step``.

        Args:
            data: the simulated state.
            command: (20,) rad servo commands (reference angles, with any lead) in actuator order.
            p_ref: (3,) m reference base position. q_ref: (4,) its orientation (w, x, y, z).
            v_ref: (6,) reference base velocity: linear (world, m/s), angular (base frame, rad/s).

        Returns:
            (6,) the assist wrench: force (world, N), torque (world, N m); zeros when strict.
        """
        cfg = self.config
        rot = _matrix(data.qpos[ROOT_QUAT])
        ctrl = np.array(command, dtype=np.float64)
        err = quat_error(q_ref, data.qpos[ROOT_QUAT])  # world
        w_ref = _matrix(q_ref) @ v_ref[3:6]  # world
        if self._stabilise:
            # base-frame roll/pitch error and rate error; the legs turn the base by -(hip + ankle) angles
            e = rot.T @ err
            rate = rot.T @ w_ref - data.qvel[3:6]
            ctrl[self._ank_roll] -= cfg.ankle_gain * e[0] + cfg.ankle_damping * rate[0]
            ctrl[self._ank_pitch] -= cfg.ankle_gain * e[1] + cfg.ankle_damping * rate[1]
            hip = np.full(2, cfg.hip_gain)
            if cfg.swing_hip_gain:
                hip[~self._on_floor(data)] = cfg.swing_hip_gain
            ctrl[self._hip_roll] -= hip * e[0]
            ctrl[self._hip_pitch] -= hip * e[1]
        data.ctrl[:] = np.clip(ctrl, self.lo, self.hi)
        data.qfrc_applied[:] = 0.0
        wrench = np.zeros(6)
        if cfg.strict:
            return wrench
        ac = cfg.assist
        force = self.mass * (ac.kp * (p_ref - data.qpos[0:3]) + ac.kd * (v_ref[0:3] - data.qvel[0:3]))
        norm = np.linalg.norm(force)
        if norm > self.fmax:
            force *= self.fmax / norm
        torque = self.inertia * (ac.kp_rot * err + ac.kd_rot * (w_ref - rot @ data.qvel[3:6]))
        norm = np.linalg.norm(torque)
        if norm > self.tmax:
            torque *= self.tmax / norm
        wrench[0:3], wrench[3:6] = force, torque
        data.qfrc_applied[0:3] = force
        data.qfrc_applied[3:6] = rot.T @ torque  # the free joint's rotational dofs are in the body frame
        return wrench


def _step_frame(model: mujoco.MjModel, data: mujoco.MjData, law: Op3Controller, commands: np.ndarray,
                ref_qpos: np.ndarray, ref_qvel: np.ndarray, f: int, sub: int) -> np.ndarray:
    """The ``sub`` physics steps from frame ``f - 1`` to ``f``, the servos and the base's reference
    interpolated per step; returns the summed assist wrench ``(6,)``."""
    total = np.zeros(6)
    for k in range(sub):
        a = (k + 1) / sub  # aim at where the reference is at the end of the step
        ctrl = (1 - a) * commands[f - 1] + a * commands[f]
        p_ref = (1 - a) * ref_qpos[f - 1, 0:3] + a * ref_qpos[f, 0:3]
        q_ref = (1 - a) * ref_qpos[f - 1, 3:7] + a * np.copysign(
            1.0, ref_qpos[f - 1, 3:7] @ ref_qpos[f, 3:7]
        ) * ref_qpos[f, 3:7]
        q_ref /= np.linalg.norm(q_ref)
        v_ref = (1 - a) * ref_qvel[f - 1, 0:6] + a * ref_qvel[f, 0:6]
        wrench = law.apply(data, ctrl, p_ref, q_ref, v_ref)
        mujoco.mj_step(model, data)
        total += wrench
    return total


def track_op3_reference(
    model: mujoco.MjModel,
    ref_qpos: np.ndarray,
    ref_qvel: np.ndarray,
    commands: np.ndarray,
    fps: float,
    config: Op3PDConfig = Op3PDConfig(),
) -> Op3Tracking:
    """Simulate the OP3 from ``ref_qpos[0]`` with its servos commanded to ``commands``.

    Args:
        model: the OP3 model (:func:`artimo.sim.op3.model.build_op3_model`).
        ref_qpos: (F, nq) reference positions (the assist tracks its base).
        ref_qvel: (F, nv) reference velocities (base angular velocity in the base frame, MuJoCo's).
        commands: (F, 20) rad servo commands in JOINT_NAMES order, linearly interpolated per step.
        fps: frame rate of the reference; must divide the physics rate.
        config: assist and strictness.

    A simulation whose positions become non-finite stops there (``diverged_frame``; a state MuJoCo itself
    reset is not detected): the clip is kept and counts as a fall (:func:`artimo.sim.op3.fall.op3_fall`).

    Raises:
        SimulationError: a frame rate that does not divide the physics rate.
        ArtimoError: ``ref_qpos``, ``ref_qvel`` or ``commands`` of the wrong shape.
    """
    frames = ref_qpos.shape[0]
    check_shape("ref_qpos", ref_qpos, (frames, model.nq))
    check_shape("ref_qvel", ref_qvel, (frames, model.nv))
    check_shape("commands", commands, (frames, model.nu))
    dt = float(model.opt.timestep)
    sub = round(1.0 / (dt * fps))
    if sub < 1 or abs(sub * dt * fps - 1.0) > 1e-4:
        raise SimulationError(f"the OP3 reference at {fps} fps does not divide the physics rate {1 / dt:.1f} Hz")
    data = mujoco.MjData(model)
    law = Op3Controller(model, config)
    feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_ank_roll_link_geom") for s in ("l", "r")]
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    limit = model.actuator_forcerange[:, 1]
    out = {
        "qpos": np.zeros((frames, model.nq)), "qvel": np.zeros((frames, model.nv)), "assist": np.zeros((frames, 6)),
        "contacts": np.zeros((frames, 2), bool), "force": np.zeros((frames, model.nu)), "sat": np.zeros(frames),
    }  # fmt: skip

    def record(f: int) -> None:
        out["qpos"][f], out["qvel"][f], out["force"][f] = data.qpos, data.qvel, data.actuator_force
        out["sat"][f] = float(np.mean(np.abs(data.actuator_force) >= 0.999 * limit))
        for i in range(data.ncon):
            con = data.contact[i]
            other = con.geom2 if con.geom1 == floor else con.geom1 if con.geom2 == floor else -1
            if other in feet:
                out["contacts"][f, feet.index(other)] = True

    data.qpos[:] = ref_qpos[0]
    data.qvel[:] = ref_qvel[0]
    mujoco.mj_forward(model, data)
    record(0)
    start = time.perf_counter()
    diverged, done = None, frames
    for f in range(1, frames):
        total = _step_frame(model, data, law, commands, ref_qpos, ref_qvel, f, sub)
        if not np.all(np.isfinite(data.qpos)):
            diverged, done = f, f + 1  # frames 1..f were stepped
            out["qpos"][f:], out["qvel"][f:] = out["qpos"][f - 1], 0.0  # the last finite state, held
            break
        out["assist"][f] = total / sub
        record(f)
    wall = time.perf_counter() - start
    if frames > 1:
        out["assist"][0] = out["assist"][1]
    return Op3Tracking(
        qpos=out["qpos"], qvel=out["qvel"], assist=out["assist"], contacts=out["contacts"],
        actuator_force=out["force"], saturated=out["sat"], sim_time=(done - 1) * sub * dt, wall_time=wall,
        physics_steps=(done - 1) * sub, diverged_frame=diverged,
    )  # fmt: skip
