"""The OP3-layout servo humanoid in physics: retarget a clip, track it, keep its joint targets.

:func:`track_op3` retargets a human :class:`~artimo.motion.Motion` onto the OP3
(:mod:`artimo.retarget.op3_retarget`), then tracks the retargeted motion with the same 480 Hz PD
tracker and bounded root assist as the skeleton humanoid (:func:`artimo.sim.tracking.track`, reused
through an OP3 :class:`~artimo.sim.humanoid.Humanoid` view of the model). The servo targets are the
retargeted joint angles: inside the joint ranges and the servo speed (4.8 rad/s) by construction.
:func:`write_op3` stores them as ``op3.npz`` (``joint_names``, ``targets``, ``fps``), which
``artimo servo --source CLIP_DIR`` streams.

By default the tracker's virtual-model support feed-forward is off for the OP3: it would add joint
torques outside the servos' +-5 Nm; the position servos alone carry the robot (plus the reported assist).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from artimo.atomic import atomic_path
from artimo.errors import SimulationError, check_finite, check_shape
from artimo.retarget import op3_robot as robot
from artimo.retarget.op3_retarget import Op3RetargetConfig, Op3Trajectory, retarget_motion
from artimo.sim.clip_metrics import fall_frame, foot_skating
from artimo.sim.humanoid import Humanoid
from artimo.sim.op3_model import Op3Indices, Op3ModelConfig, build_op3_spec, state_to_qpos
from artimo.sim.reference import Reference, resample_motion
from artimo.sim.tracking import TrackConfig, track

__all__ = ["Op3Result", "Op3TrackConfig", "op3_humanoid", "op3_reference", "read_op3", "servo_commands", "track_op3", "write_op3"]

log = logging.getLogger(__name__)

_SOLE_POINTS = ("l_heel", "l_sole_front", "r_heel", "r_sole_front")


@dataclass(frozen=True)
class Op3TrackConfig:
    """Retargeting and tracking of the OP3.

    Attributes:
        retarget: the retargeting settings.
        model: the MuJoCo model settings.
        track: the PD tracker and root assist (``strict`` for PD alone).
        fps: frame rate the clip is resampled to when it differs (must divide the physics rate).
        simulate: run the physics (False: retarget only; ``qpos`` is then the kinematic reference).
        command: what the simulated servos are commanded: ``"position"`` the retargeted angles;
            ``"lead"`` those plus ``(damping qdot + armature qddot) / kp`` (cancels the servo's lag);
            ``"inverse_dynamics"`` those plus ``tau / kp`` for the ``mj_inverse`` joint torques of the
            reference (lag, gravity and contact loads). Commands stay in the joint ranges and the
            torque still passes the servos' +-5 Nm; ``targets`` are always the retargeted angles.
    """

    retarget: Op3RetargetConfig = field(default_factory=Op3RetargetConfig)
    model: Op3ModelConfig = field(default_factory=Op3ModelConfig)
    track: TrackConfig = field(default_factory=lambda: TrackConfig(support=False))
    fps: float = 30.0
    simulate: bool = True
    command: Literal["position", "lead", "inverse_dynamics"] = "lead"


@dataclass
class Op3Result:
    """A clip on the OP3.

    Attributes:
        joint_names: (20,) servo joint names in ID order (:data:`~artimo.retarget.op3_robot.JOINT_NAMES`).
        targets: (F, 20) rad, servo goal positions per frame, at ``fps``.
        qpos: (F, nq) simulated MuJoCo positions (free base first), or the reference if not simulated.
        reference_qpos: (F, nq) the retargeted (kinematic) positions.
        fps: frames per second.
        metrics: JSON-ready numbers (retargeting and tracking; lengths in mm).
        trajectory: the retargeting result (per-frame state, errors, contacts, timings).
    """

    joint_names: tuple[str, ...]
    targets: np.ndarray
    qpos: np.ndarray
    reference_qpos: np.ndarray
    fps: float
    metrics: dict
    trajectory: Op3Trajectory


def op3_humanoid(config: Op3ModelConfig | None = None) -> Humanoid:
    """The OP3 model as a :class:`~artimo.sim.humanoid.Humanoid`, the view the tracker works on."""
    spec = build_op3_spec(Op3ModelConfig() if config is None else config)
    model = spec.compile()
    idx = Op3Indices.of(model)
    feet = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_ank_roll_link_geom") for s in ("l", "r"))
    values = {
        "model": model, "xml": spec.to_xml(), "skeleton": None, "root": 0, "ancestors": (),
        "body_ids": idx.body[:1].copy(), "hinge_qpos": (), "hinge_dof": (), "hinge_order": (),
        "actuated_qpos": idx.qpos.copy(), "actuated_dof": idx.dof.copy(), "feet": (), "foot_geoms": feet,
        "mass": float(np.sum(model.body_mass)), "height": 0.5, "kp": model.actuator_gainprm[:, 0].copy(),
        "rest_local": np.zeros((0, 3, 3)),
    }  # fmt: skip
    # The skeleton humanoid's dataclass grows with the tracker; fields it has that the OP3 view does not
    # know are skeleton-specific (the tracker reads only the model, addresses, feet, mass and height).
    names = {f.name for f in dataclasses.fields(Humanoid)}
    kwargs = {k: v for k, v in values.items() if k in names}
    for f in dataclasses.fields(Humanoid):
        if f.name not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            log.debug("OP3 humanoid view: field %s left empty", f.name)
            kwargs[f.name] = None
    return Humanoid(**kwargs)


def op3_reference(humanoid: Humanoid, trajectory: Op3Trajectory) -> Reference:
    """The tracker's reference from a retargeted trajectory (qpos, finite-difference qvel and qacc)."""
    model = humanoid.model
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
    return Reference(fps=trajectory.fps, qpos=qpos, qvel=qvel, qacc=qacc, ground_shift=0.0, motion=None)


def servo_commands(humanoid: Humanoid, ref: Reference, mode: str) -> Reference:
    """``ref`` with its joint angles replaced by servo commands (see :attr:`Op3TrackConfig.command`)."""
    if mode == "position":
        return ref
    model = humanoid.model
    act_q, act_d = humanoid.actuated_qpos, humanoid.actuated_dof
    kp = humanoid.kp
    if mode == "lead":
        tau = model.dof_damping[act_d] * ref.qvel[:, act_d] + model.dof_armature[act_d] * ref.qacc[:, act_d]
    elif mode == "inverse_dynamics":
        data = mujoco.MjData(model)
        tau = np.zeros((ref.num_frames, len(act_d)))
        for f in range(ref.num_frames):
            data.qpos[:], data.qvel[:], data.qacc[:] = ref.qpos[f], ref.qvel[f], ref.qacc[f]
            mujoco.mj_inverse(model, data)
            tau[f] = data.qfrc_inverse[act_d]
    else:
        raise SimulationError(f"unknown OP3 command mode {mode!r}; expected position, lead or inverse_dynamics")
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    qpos = ref.qpos.copy()
    qpos[:, act_q] = np.clip(ref.qpos[:, act_q] + tau / kp, lo, hi)
    return replace(ref, qpos=qpos)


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


def track_op3(reference, profile, config: Op3TrackConfig = Op3TrackConfig()) -> Op3Result:
    """Retarget ``reference`` (an :class:`artimo.motion.Motion`) onto the OP3 and track it.

    Args:
        reference: the human clip (resampled to ``config.fps`` if at another rate, with a log note).
        profile: its :class:`artimo.motion.SkeletonProfile`.
        config: retargeting and tracking settings.

    Raises:
        SimulationError: fewer than 2 frames, or a diverged simulation.
        RetargetError: a skeleton the profile does not fit.
    """
    frames = reference.rotations.shape[0]
    if frames < 2:
        raise SimulationError(f"the clip has {frames} frames; the OP3 tracker needs at least 2")
    motion = reference
    if abs(reference.fps - config.fps) > 1e-9:
        log.warning("OP3: resampling the clip from %.3f to %.3f fps", reference.fps, config.fps)
        motion = resample_motion(reference, config.fps)
    traj = retarget_motion(motion, profile, config.retarget)
    humanoid = op3_humanoid(config.model)
    model = humanoid.model
    ref = op3_reference(humanoid, traj)
    metrics = _retarget_metrics(traj)
    metrics["fps"] = float(traj.fps)
    metrics["resampled_from_fps"] = None if motion is reference else float(reference.fps)
    qpos = ref.qpos
    if config.simulate:
        result = track(humanoid, servo_commands(humanoid, ref, config.command), config.track)
        qpos = result.qpos
        weight = humanoid.weight
        force = np.linalg.norm(result.assist[:, :3], axis=1) / weight
        sim_soles = _site_positions(model, qpos, _SOLE_POINTS)
        ref_soles = _site_positions(model, ref.qpos, _SOLE_POINTS)
        sim_head = _site_positions(model, qpos, ("head",))[:, 0, 2]
        ref_head = _site_positions(model, ref.qpos, ("head",))[:, 0, 2]
        body_err = np.linalg.norm(qpos[:, :3] - ref.qpos[:, :3], axis=1)
        fall = fall_frame(sim_head, ref_head, body_err)
        joint_err = qpos[:, humanoid.actuated_qpos] - ref.qpos[:, humanoid.actuated_qpos]
        metrics.update(
            {
                "strict": bool(config.track.strict),
                "assist_force_mean_bw": float(force.mean()),
                "assist_force_p95_bw": float(np.percentile(force, 95)),
                "assist_torque_mean_nm": float(np.linalg.norm(result.assist[:, 3:], axis=1).mean()),
                "fall_frame": fall,
                "fell": fall is not None,
                "base_error_mm": float(1e3 * body_err.mean()),
                "joint_error_rms_rad": float(np.sqrt(np.mean(joint_err**2))),
                "actuator_saturation_share": float(result.saturated.mean()),
                "foot_skating_reference_mm": foot_skating(ref_soles)["skating_mm"],
                "foot_skating_sim_mm": foot_skating(sim_soles)["skating_mm"],
                "penetration_mean_mm": float(1e3 * np.mean(np.clip(-sim_soles[..., 2].min(axis=1), 0.0, None))),
                "real_time_factor": float(result.real_time_factor),
            }
        )  # fmt: skip
    check_finite("OP3 targets", traj.joints)
    return Op3Result(
        joint_names=robot.JOINT_NAMES, targets=traj.joints.copy(), qpos=qpos, reference_qpos=ref.qpos,
        fps=float(traj.fps), metrics=metrics, trajectory=traj,
    )  # fmt: skip


def write_op3(clip_dir: str | Path, result: Op3Result) -> Path:
    """Write ``clip_dir/op3.npz`` (``joint_names (20,)``, ``targets (F, 20)`` rad, ``fps``) atomically.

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
    path = Path(clip_dir) / "op3.npz"
    with atomic_path(path) as tmp:
        np.savez(tmp, joint_names=np.array(robot.JOINT_NAMES), targets=targets, fps=np.float64(result.fps))
    return path


def read_op3(path: str | Path) -> tuple[tuple[str, ...], np.ndarray, float]:
    """Read an ``op3.npz`` back: ``(joint_names, targets (F, 20) rad, fps)``."""
    with np.load(Path(path), allow_pickle=False) as data:
        return tuple(str(n) for n in data["joint_names"]), np.asarray(data["targets"]), float(data["fps"])
