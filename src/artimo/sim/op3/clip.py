"""The OP3-layout servo humanoid in physics: retarget a clip, track it, keep its joint targets.

:func:`track_op3` retargets a human :class:`~artimo.motion.Motion` onto the OP3
(:mod:`artimo.retarget.op3_retarget`), then tracks the retargeted motion at 480 Hz with the servos'
PD and a bounded root assist (:mod:`artimo.sim.op3.tracking`: every joint torque goes through the
+-5 Nm servos; the assist's size is in the metrics). The servo targets are the retargeted joint angles:
inside the joint ranges and the servo speed (4.8 rad/s) by construction. A fall of the simulated robot
(:mod:`artimo.sim.op3.fall`: the head low or the base far from the reference's) is in the metrics and
logged. :func:`write_op3` stores the targets as ``op3.npz`` (``joint_names``, ``targets``, ``fps``, and
whether the simulation fell: ``fallen``, ``fall_time_s``, the criterion), which ``artimo servo --source
CLIP_DIR`` streams (a clip whose simulation fell only with ``--allow-fallen``).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from artimo.atomic import atomic_path
from artimo.config import config_to_dict
from artimo.errors import SimulationError, check_finite, check_shape
from artimo.retarget.op3_retarget import Op3RetargetConfig, Op3Trajectory, retarget_motion
from artimo.robots import op3 as robot
from artimo.sim.humanoid.reference import resample_motion
from artimo.sim.op3.fall import Op3FallConfig, op3_fall
from artimo.sim.op3.model import Op3Indices, Op3ModelConfig, build_op3_model, state_to_qpos
from artimo.sim.op3.tracking import Op3PDConfig, Op3Tracking, track_op3_reference
from artimo.sim.recording.clip_metrics import sole_corner_skating

__all__ = [
    "Op3Reference",
    "Op3Result",
    "Op3TrackConfig",
    "op3_reference",
    "read_op3",
    "servo_commands",
    "track_op3",
    "write_op3",
]

log = logging.getLogger(__name__)

_SOLE_POINTS = ("l_heel", "l_sole_front", "r_heel", "r_sole_front")


@dataclass(frozen=True)
class Op3TrackConfig:
    """Retargeting and tracking of the OP3.

    Attributes:
        retarget: the retargeting settings.
        model: the MuJoCo model settings.
        track: the PD tracking and root assist (``strict`` for PD alone).
        fps: frame rate the clip is resampled to when it differs (must divide the physics rate).
        simulate: run the physics (False: retarget only; ``qpos`` is then the kinematic reference).
        command: what the simulated servos are commanded: ``"position"`` the retargeted angles;
            ``"lead"`` those plus ``(damping qdot + armature qddot) / kp`` (cancels the servo's lag);
            ``"inverse_dynamics"`` those plus ``tau / kp`` for the ``mj_inverse`` joint torques of the
            reference (lag, gravity and contact loads). Commands stay in the joint ranges and the
            torque still passes the servos' +-5 Nm; ``targets`` are always the retargeted angles.
        fall: when the simulated robot counts as fallen (:class:`~artimo.sim.op3.fall.Op3FallConfig`).
    """

    retarget: Op3RetargetConfig = field(default_factory=Op3RetargetConfig)
    model: Op3ModelConfig = field(default_factory=Op3ModelConfig)
    track: Op3PDConfig = field(default_factory=Op3PDConfig)
    fps: float = 30.0
    simulate: bool = True
    command: Literal["position", "lead", "inverse_dynamics"] = "lead"
    fall: Op3FallConfig = field(default_factory=Op3FallConfig)


@dataclass
class Op3Result:
    """A clip on the OP3.

    Attributes:
        joint_names: (20,) servo joint names in ID order (:data:`~artimo.robots.op3.JOINT_NAMES`).
        targets: (F, 20) rad, servo goal positions per frame, at ``fps``.
        qpos: (F, nq) simulated MuJoCo positions (free base first), or the reference if not simulated.
        reference_qpos: (F, nq) the retargeted (kinematic) positions.
        fps: frames per second.
        metrics: JSON-ready numbers (retargeting and tracking; lengths in mm).
        trajectory: the retargeting result (per-frame state, errors, contacts, timings).
        config: the settings it was made with (saved in ``op3.npz``), or None.
    """

    joint_names: tuple[str, ...]
    targets: np.ndarray
    qpos: np.ndarray
    reference_qpos: np.ndarray
    fps: float
    metrics: dict
    trajectory: Op3Trajectory
    config: Op3TrackConfig | None = None

    @property
    def fallen(self) -> bool:
        """Whether the simulated robot fell (False when not simulated)."""
        return bool(self.metrics.get("fell", False))


@dataclass(frozen=True)
class Op3Reference:
    """The retargeted motion in MuJoCo coordinates.

    Attributes:
        qpos: (F, nq). qvel: (F, nv) by finite differences (base angular velocity in the base frame).
        qacc: (F, nv). fps: frames per second.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    fps: float


def op3_reference(model: mujoco.MjModel, trajectory: Op3Trajectory) -> Op3Reference:
    """MuJoCo positions, velocities and accelerations of a retargeted trajectory."""
    qpos = state_to_qpos(trajectory.states, model)
    frames = qpos.shape[0]
    qvel = np.zeros((frames, model.nv))
    v = np.zeros(model.nv)
    for f in range(frames - 1):
        mujoco.mj_differentiatePos(model, v, 1.0 / trajectory.fps, qpos[f], qpos[f + 1])
        qvel[f] = v
    if frames > 2:
        qvel[1:-1] = 0.5 * (qvel[:-2] + qvel[1:-1])
    if frames > 1:
        qvel[-1] = qvel[-2]
    qacc = np.gradient(qvel, 1.0 / trajectory.fps, axis=0) if frames > 2 else np.zeros_like(qvel)
    return Op3Reference(qpos, qvel, qacc, float(trajectory.fps))


def servo_commands(model: mujoco.MjModel, ref: Op3Reference, mode: str) -> np.ndarray:
    """(F, 20) rad servo commands for ``ref`` (see :attr:`Op3TrackConfig.command`), inside the ranges."""
    idx = Op3Indices.of(model)
    q = ref.qpos[:, idx.qpos]
    if mode == "position":
        return q.copy()
    if mode == "lead":
        tau = model.dof_damping[idx.dof] * ref.qvel[:, idx.dof] + model.dof_armature[idx.dof] * ref.qacc[:, idx.dof]
    elif mode == "inverse_dynamics":
        data = mujoco.MjData(model)
        tau = np.zeros_like(q)
        for f in range(q.shape[0]):
            data.qpos[:], data.qvel[:], data.qacc[:] = ref.qpos[f], ref.qvel[f], ref.qacc[f]
            mujoco.mj_inverse(model, data)
            tau[f] = data.qfrc_inverse[idx.dof]
    else:
        raise SimulationError(f"unknown OP3 command mode {mode!r}; expected position, lead or inverse_dynamics")
    kp = model.actuator_gainprm[:, 0]
    return np.clip(q + tau / kp, model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1])


def _site_positions(model: mujoco.MjModel, qpos: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """(F, P, 3) world positions of sites ``names`` for each row of ``qpos``."""
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in names]
    out = np.empty((qpos.shape[0], len(ids), 3))
    for f, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[f] = data.site_xpos[ids]
    return out


def _retarget_metrics(traj: Op3Trajectory) -> dict:
    ms = 1e3 * traj.solve_times[1:] if len(traj.solve_times) > 1 else 1e3 * traj.solve_times
    q = traj.joints
    speed = np.abs(np.diff(q, axis=0)) * traj.fps if len(q) > 1 else np.zeros((1, robot.NUM_JOINTS))
    err = 1e3 * traj.keypoint_errors
    return {
        "retarget_solver": traj.solver,
        "retarget_scale": traj.scale,
        "retarget_ms_p50": float(np.median(ms)),
        "retarget_ms_p95": float(np.percentile(ms, 95)),
        "retarget_iterations_mean": float(np.mean(traj.iterations[1:] if len(q) > 1 else traj.iterations)),
        "keypoint_error_mm": float(err.mean()),
        "keypoint_error_p95_mm": float(np.percentile(err.mean(axis=1), 95)),
        "contact_share": [float(v) for v in traj.contacts.mean(axis=0)],
        "target_speed_max_rad_s": float(speed.max()),
        "joint_limit_violations": int(np.sum((q < robot.JOINT_LOWER - 1e-9) | (q > robot.JOINT_UPPER + 1e-9))),
    }


def _tracking_metrics(model: mujoco.MjModel, ref: Op3Reference, result: Op3Tracking, config: Op3TrackConfig) -> dict:
    """The simulated clip's metrics: assist, the fall (:func:`~artimo.sim.op3.fall.op3_fall`, logged),
    base and joint errors, saturation, skating and penetration."""
    idx = Op3Indices.of(model)
    qpos = result.qpos
    weight = float(np.sum(model.body_mass)) * float(np.linalg.norm(model.opt.gravity))
    force = np.linalg.norm(result.assist[:, :3], axis=1) / weight
    sim_soles = _site_positions(model, qpos, _SOLE_POINTS)
    ref_soles = _site_positions(model, ref.qpos, _SOLE_POINTS)
    sim_head = _site_positions(model, qpos, ("head",))[:, 0, 2]
    ref_head = _site_positions(model, ref.qpos, ("head",))[:, 0, 2]
    body_err = np.linalg.norm(qpos[:, :3] - ref.qpos[:, :3], axis=1)
    fall = op3_fall(sim_head, ref_head, body_err, ref.fps, config.fall, result.diverged_frame)
    if fall["fell"]:
        log.warning("the OP3 fell at %.2f s (frame %d, %s); op3.npz records it", fall["fall_time_s"],
                    fall["fall_frame"], fall["fall_cause"])
    joint_err = qpos[:, idx.qpos] - ref.qpos[:, idx.qpos]
    return {
        "strict": bool(config.track.strict),
        "assist_force_mean_bw": float(force.mean()),
        "assist_force_p95_bw": float(np.percentile(force, 95)),
        "assist_torque_mean_nm": float(np.linalg.norm(result.assist[:, 3:], axis=1).mean()),
        **fall,
        "base_error_mm": float(1e3 * body_err.mean()),
        "joint_error_rms_rad": float(np.sqrt(np.mean(joint_err**2))),
        "actuator_saturation_share": float(result.saturated.mean()),
        "foot_skating_reference_mm": sole_corner_skating(ref_soles)["skating_mm"],
        "foot_skating_sim_mm": sole_corner_skating(sim_soles)["skating_mm"],
        "penetration_mean_mm": float(1e3 * np.mean(np.clip(-sim_soles[..., 2].min(axis=1), 0.0, None))),
        "real_time_factor": float(result.real_time_factor),
    }  # fmt: skip


def track_op3(
    reference, profile, config: Op3TrackConfig = Op3TrackConfig(), contacts: np.ndarray | None = None
) -> Op3Result:
    """Retarget ``reference`` (an :class:`artimo.motion.Motion`) onto the OP3 and track it.

    Args:
        reference: the human clip (resampled to ``config.fps`` if at another rate, with a log note).
        profile: its :class:`artimo.motion.SkeletonProfile`.
        config: retargeting and tracking settings.
        contacts: (F, 4) bool foot contacts of ``reference`` in ``profile.contact_joints`` order (left
            ankle, left toe, right ankle, right toe): the generator's, which ``artimo play`` keeps with a
            recording (generated stance feet skate; labelled from the poses, a turn has no stance); or
            None: labelled from the poses.

    Raises:
        SimulationError: fewer than 2 frames, or (with ``config.simulate``) as
            :func:`~artimo.sim.op3.tracking.track_op3_reference`.
        RetargetError: a skeleton the profile does not fit.
        ArtimoError: ``contacts`` not of shape (F, 4), or non-finite retargeted targets.
    """
    frames = reference.rotations.shape[0]
    if frames < 2:
        raise SimulationError(f"the clip has {frames} frames; the OP3 tracker needs at least 2")
    motion = reference
    if abs(reference.fps - config.fps) > 1e-9:
        log.warning("OP3: resampling the clip from %.3f to %.3f fps", reference.fps, config.fps)
        motion = resample_motion(reference, config.fps)
    if contacts is not None:
        contacts = np.asarray(contacts, dtype=bool)
        check_shape("contacts", contacts, (frames, 4))
        if motion is not reference:  # the nearest source frame of each resampled one
            src = np.rint(np.arange(motion.rotations.shape[0]) * reference.fps / config.fps).astype(int)
            contacts = contacts[np.clip(src, 0, frames - 1)]
    traj = retarget_motion(motion, profile, config.retarget, contacts=contacts)
    model = build_op3_model(config.model)
    ref = op3_reference(model, traj)
    metrics = _retarget_metrics(traj)
    metrics["fps"] = float(traj.fps)
    metrics["resampled_from_fps"] = None if motion is reference else float(reference.fps)
    qpos = ref.qpos
    if config.simulate:
        result = track_op3_reference(
            model, ref.qpos, ref.qvel, servo_commands(model, ref, config.command), ref.fps, config.track
        )
        qpos = result.qpos
        metrics.update(_tracking_metrics(model, ref, result, config))
    metrics["simulated"] = bool(config.simulate)
    check_finite("OP3 targets", traj.joints)
    return Op3Result(
        joint_names=robot.JOINT_NAMES, targets=traj.joints.copy(), qpos=qpos, reference_qpos=ref.qpos,
        fps=float(traj.fps), metrics=metrics, trajectory=traj, config=config,
    )  # fmt: skip


def write_op3(clip_dir: str | Path, result: Op3Result) -> Path:
    """Write ``clip_dir/op3.npz`` atomically.

    Its arrays: ``joint_names (20,)``, ``targets (F, 20)`` rad, ``fps``; ``simulated`` (bool: the
    physics ran), ``fallen`` (bool: the simulated robot fell), ``fall_time_s`` (s, NaN without a fall),
    ``fall_frame`` (-1 without), ``fall_cause`` (see :func:`~artimo.sim.op3.fall.op3_fall`; "" without),
    ``fall_config`` (the criterion, JSON) and ``config`` (the resolved :class:`Op3TrackConfig`, JSON;
    "{}" when unknown).

    Raises:
        SimulationError: targets of the wrong shape, not finite, or outside the joint ranges.
    """
    targets = np.asarray(result.targets, dtype=np.float64)
    try:
        check_shape("OP3 targets", targets, (None, robot.NUM_JOINTS))
        check_finite("OP3 targets", targets)
    except Exception as exc:  # ArtimoError from the checks: re-raise in the simulation family
        raise SimulationError(str(exc)) from exc
    bad = (targets < robot.JOINT_LOWER - 1e-9) | (targets > robot.JOINT_UPPER + 1e-9)
    if bad.any():
        f, j = (int(v) for v in np.argwhere(bad)[0])
        raise SimulationError(
            f"OP3 target {targets[f, j]:.4f} rad of {robot.JOINT_NAMES[j]} at frame {f} is outside "
            f"[{robot.JOINT_LOWER[j]:.3f}, {robot.JOINT_UPPER[j]:.3f}]; refusing to write it"
        )
    m, cfg = result.metrics, result.config
    fall_time = m.get("fall_time_s")
    fall_cfg = cfg.fall if cfg is not None else Op3FallConfig()
    path = Path(clip_dir) / "op3.npz"
    with atomic_path(path) as tmp:
        np.savez(
            tmp, joint_names=np.array(robot.JOINT_NAMES), targets=targets, fps=np.float64(result.fps),
            simulated=np.bool_(m.get("simulated", cfg.simulate if cfg is not None else False)),
            fallen=np.bool_(result.fallen), fall_time_s=np.float64(np.nan if fall_time is None else fall_time),
            fall_frame=np.int64(-1 if m.get("fall_frame") is None else m["fall_frame"]),
            fall_cause=np.str_(m.get("fall_cause") or ""), fall_config=np.str_(json.dumps(config_to_dict(fall_cfg))),
            config=np.str_(json.dumps(config_to_dict(cfg)) if cfg is not None else "{}"),
        )  # fmt: skip
    return path


def read_op3(path: str | Path) -> tuple[tuple[str, ...], np.ndarray, float]:
    """Read an ``op3.npz`` back: ``(joint_names, targets (F, 20) rad, fps)``."""
    with np.load(Path(path), allow_pickle=False) as data:
        return tuple(str(n) for n in data["joint_names"]), np.asarray(data["targets"]), float(data["fps"])
