"""From a skeleton pose to humanoid coordinates, and back.

The skeleton humanoid needs no IK: the root's global pose becomes the free joint (y-up library
frame mapped to the z-up MuJoCo world by :data:`~artimo.sim.humanoid.model.Y_UP_TO_MJ`), and every other
joint's local rotation becomes its hinge angles, the intrinsic Euler angles in the BVH channel order
(unwrapped along time so that PD targets never jump by 2 pi). The reference is grounded (the soles'
low percentile put at height 0) and interpolated between frames (lerp hinges, slerp the root).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from artimo.errors import SimulationError, check_finite
from artimo.sim.constants import ROOT_POS, ROOT_QUAT
from artimo.sim.humanoid.model import Y_UP_TO_MJ, Humanoid

__all__ = [
    "Reference",
    "ReferenceConfig",
    "body_summary",
    "build_reference",
    "reference_derivatives",
    "interpolate",
    "motion_to_qpos",
    "qpos_to_local",
    "resample_motion",
    "root_globals",
    "sole_points",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReferenceConfig:
    """Grounding of the reference.

    Attributes:
        ground: shift the clip vertically so that its floor is at height 0 (mocap floors are rarely
            at exactly 0): the floor is the ``ground_percentile`` of the heights of the sole corners
            while they stand still (horizontal speed below ``still_speed``), i.e. in stance.
        ground_percentile: percent, 0-100.
        still_speed: m/s.
    """

    ground: bool = True
    ground_percentile: float = 25.0
    still_speed: float = 0.1


@dataclass
class Reference:
    """A reference trajectory in humanoid coordinates at the clip's frame rate.

    Attributes:
        fps: frames per second.
        qpos: (F, nq) MuJoCo positions (free root: position m, quaternion wxyz; hinges rad).
        qvel: (F, nv) velocities by finite differences (m/s, rad/s; root angular in the body frame).
        qacc: (F, nv) accelerations by finite differences.
        ground_shift: metres added to the root height by grounding.
        motion: the (resampled) kinematic motion it came from.
    """

    fps: float
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    ground_shift: float
    motion: object

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])


def resample_motion(motion, fps: float):
    """Resample ``motion`` to ``fps`` (slerp rotations, lerp translations); same duration.

    Returns a new Motion (``dataclasses.replace``) with ``F' = floor(duration * fps) + 1`` frames.
    """
    F = motion.rotations.shape[0]
    if F < 2 or abs(motion.fps - fps) < 1e-9:
        return motion
    t_src = np.arange(F) / motion.fps
    t_dst = np.arange(int(np.floor(t_src[-1] * fps + 1e-9)) + 1) / fps
    J = motion.rotations.shape[1]
    rot = np.empty((len(t_dst), J, 4))
    for j in range(J):
        q = motion.rotations[:, j][:, [1, 2, 3, 0]]
        r = Slerp(t_src, Rotation.from_quat(q))(t_dst).as_quat()
        rot[:, j] = r[:, [3, 0, 1, 2]]
    tr = np.empty((len(t_dst), J, 3))
    for j in range(J):
        for a in range(3):
            tr[:, j, a] = np.interp(t_dst, t_src, motion.translations[:, j, a])
    return dataclasses.replace(motion, rotations=rot, translations=tr, fps=float(fps))


def _mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz -> (..., 3, 3)."""
    shape = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(*shape, 3, 3)


def root_globals(humanoid: Humanoid, rotations: np.ndarray, translations: np.ndarray):
    """Global rotation (F, 3, 3) and position (F, 3), y-up, of the root joint (through its ancestors)."""
    sk = humanoid.skeleton
    chain = [humanoid.root]
    while sk.parents[chain[-1]] >= 0:
        chain.append(sk.parents[chain[-1]])
    chain = chain[::-1]
    F = rotations.shape[0]
    R = np.tile(np.eye(3), (F, 1, 1))
    p = np.zeros((F, 3))
    for j in chain:
        p = p + np.einsum("fab,fb->fa", R, translations[:, j])
        R = R @ _mat(rotations[:, j])
    return R, p


def motion_to_qpos(humanoid: Humanoid, rotations: np.ndarray, translations: np.ndarray,
                   unwrap: bool = True) -> np.ndarray:
    """Skeleton poses to MuJoCo qpos, (F, J, 4) wxyz and (F, J, 3) m -> (F, nq), ungrounded.

    Hinge angles are the intrinsic Euler angles, in the joint's channel order, of its local rotation
    relative to the stand pose (``rest_local^T R``; the BVH angles themselves when built from the rest pose).
    """
    model = humanoid.model
    F = rotations.shape[0]
    qpos = np.zeros((F, model.nq))
    R, p = root_globals(humanoid, rotations, translations)
    qpos[:, ROOT_POS] = p @ Y_UP_TO_MJ.T
    Rmj = np.einsum("ab,fbc->fac", Y_UP_TO_MJ, R)
    quat = Rotation.from_matrix(Rmj).as_quat()[:, [3, 0, 1, 2]]
    qpos[:, ROOT_QUAT] = quat
    for j, adr in enumerate(humanoid.hinge_qpos):
        if not adr:
            continue
        dev = np.einsum("ba,fbc->fac", humanoid.rest_local[j], _mat(rotations[:, j]))  # R0^T R
        ang = Rotation.from_matrix(dev).as_euler(humanoid.hinge_order[j], degrees=False)
        if unwrap:
            ang = np.unwrap(ang, axis=0)
        qpos[:, list(adr)] = ang
    # keep quaternion signs continuous for slerp
    dots = np.sum(qpos[1:, 3:7] * qpos[:-1, 3:7], axis=1)
    flip = np.cumprod(np.where(dots < 0, -1.0, 1.0))
    qpos[1:, 3:7] *= flip[:, None]
    return qpos


def qpos_to_local(humanoid: Humanoid, qpos: np.ndarray, template_rotations: np.ndarray,
                  template_translations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo qpos (F, nq) back to skeleton local rotations (F, J, 4) and translations (F, J, 3).

    Joints above the root keep the template's (reference) values; the root's local transform is the
    simulated global pose seen from its ancestors; other joints take their hinge angles.
    """
    sk = humanoid.skeleton
    rot = template_rotations.copy()
    tr = template_translations.copy()
    r = humanoid.root
    par = sk.parents[r]
    Rg_mj = _mat(qpos[:, ROOT_QUAT])
    Rg = np.einsum("ba,fbc->fac", Y_UP_TO_MJ, Rg_mj)  # A^T R
    pg = qpos[:, ROOT_POS] @ Y_UP_TO_MJ  # A^T p
    if par >= 0:
        # the parent's global frame from the template (ancestors are not simulated)
        fake = dataclasses.replace(humanoid, root=par)
        Rp, pp = root_globals(fake, template_rotations, template_translations)
        Rl = np.einsum("fba,fbc->fac", Rp, Rg)
        pl = np.einsum("fba,fb->fa", Rp, pg - pp)
    else:
        Rl, pl = Rg, pg
    rot[:, r] = Rotation.from_matrix(Rl).as_quat()[:, [3, 0, 1, 2]]
    tr[:, r] = pl
    for j, adr in enumerate(humanoid.hinge_qpos):
        if adr:
            dev = Rotation.from_euler(humanoid.hinge_order[j], qpos[:, list(adr)]).as_matrix()
            q = Rotation.from_matrix(np.einsum("ab,fbc->fac", humanoid.rest_local[j], dev)).as_quat()
            rot[:, j] = q[:, [3, 0, 1, 2]]
    return rot, tr


def sole_points(humanoid: Humanoid, qpos: np.ndarray) -> np.ndarray:
    """World positions (F, G, 4, 3), z-up, of the four bottom corners of each sole box."""
    model = humanoid.model
    data = mujoco.MjData(model)
    corners = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)])
    out = np.empty((qpos.shape[0], len(humanoid.foot_geoms), 4, 3))
    for f in range(qpos.shape[0]):
        data.qpos[:] = qpos[f]
        mujoco.mj_kinematics(model, data)
        for k, g in enumerate(humanoid.foot_geoms):
            R = data.geom_xmat[g].reshape(3, 3)
            out[f, k] = data.geom_xpos[g] + (corners * model.geom_size[g]) @ R.T
    return out


def body_summary(humanoid: Humanoid, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame of ``qpos`` (F, nq): positions (F, Js, 3) of the simulated joints (z-up, m), the sole
    corners (F, G, 4, 3), and the height (F,) of the lowest point of any geom (boxes by their corners,
    capsules and spheres exactly)."""
    model = humanoid.model
    data = mujoco.MjData(model)
    F = qpos.shape[0]
    bodies = humanoid.body_ids[humanoid.simulated]
    corners8 = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    soles4 = corners8[corners8[:, 2] < 0]
    joints = np.empty((F, len(bodies), 3))
    soles = np.empty((F, len(humanoid.foot_geoms), 4, 3))
    lowest = np.empty(F)
    gtype = model.geom_type
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] > 0]
    for f in range(F):
        data.qpos[:] = qpos[f]
        mujoco.mj_kinematics(model, data)
        joints[f] = data.xpos[bodies]
        low = np.inf
        for g in geoms:
            R = data.geom_xmat[g].reshape(3, 3)
            c = data.geom_xpos[g]
            size = model.geom_size[g]
            if gtype[g] == mujoco.mjtGeom.mjGEOM_BOX:
                low = min(low, float(np.min(c[2] + (corners8 * size) @ R[2])))
            elif gtype[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                low = min(low, float(c[2] - abs(R[2, 2]) * size[1] - size[0]))
            else:
                low = min(low, float(c[2] - size[0]))
        lowest[f] = low
        for k, g in enumerate(humanoid.foot_geoms):
            R = data.geom_xmat[g].reshape(3, 3)
            soles[f, k] = data.geom_xpos[g] + (soles4 * model.geom_size[g]) @ R.T
    return joints, soles, lowest


def _differentiate(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    F = qpos.shape[0]
    qvel = np.zeros((F, model.nv))
    v = np.zeros(model.nv)
    for f in range(F - 1):
        mujoco.mj_differentiatePos(model, v, 1.0 / fps, qpos[f], qpos[f + 1])
        qvel[f] = v
    if F > 1:
        # central values: average of the two one-sided differences
        qvel[1:-1] = 0.5 * (qvel[:-2] + qvel[1:-1])
        qvel[-1] = qvel[-2]
    return qvel


def reference_derivatives(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """The reference's velocities (F, nv) and accelerations (F, nv) of its poses ``qpos`` (F, nq) at ``fps``:
    central differences (one-sided at the ends), the same for a whole clip and for the live look-ahead window."""
    qvel = _differentiate(model, qpos, fps)
    qacc = np.gradient(qvel, 1.0 / fps, axis=0) if qpos.shape[0] > 2 else np.zeros_like(qvel)
    return qvel, qacc


def build_reference(humanoid: Humanoid, motion, config: ReferenceConfig = ReferenceConfig()) -> Reference:
    """The grounded humanoid reference of ``motion`` (any frame rate; resample first if needed)."""
    sk = humanoid.skeleton
    if tuple(motion.skeleton.names) != tuple(sk.names):
        raise SimulationError(
            f"the motion's skeleton ({len(motion.skeleton.names)} joints) is not the humanoid's "
            f"({len(sk.names)} joints); build the humanoid from this motion's skeleton"
        )
    if motion.rotations.shape[0] < 2:
        raise SimulationError(f"the clip has {motion.rotations.shape[0]} frames; tracking needs at least 2")
    check_finite("motion.rotations", motion.rotations)
    check_finite("motion.translations", motion.translations)
    qpos = motion_to_qpos(humanoid, motion.rotations, motion.translations)
    shift = 0.0
    if config.ground:
        pts = sole_points(humanoid, qpos).reshape(qpos.shape[0], -1, 3)
        speed = np.linalg.norm(np.diff(pts[..., :2], axis=0), axis=-1) * motion.fps  # (F-1, P)
        z = pts[1:, :, 2]
        still = z[speed < config.still_speed]
        if still.size < 10:  # no stance found: the lowest points of the clip
            still = pts[..., 2].min(axis=1)
        shift = -float(np.percentile(still, config.ground_percentile))
        qpos[:, 2] += shift
    qvel, qacc = reference_derivatives(humanoid.model, qpos, motion.fps)
    log.debug("reference: %d frames at %.1f fps, ground shift %.1f mm", qpos.shape[0], motion.fps, 1e3 * shift)
    return Reference(fps=float(motion.fps), qpos=qpos, qvel=qvel, qacc=qacc, ground_shift=shift, motion=motion)


def interpolate(ref: Reference, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference qpos (S, nq) and qvel (S, nv) at ``times`` (S,) s: lerp hinges, slerp the root."""
    F = ref.num_frames
    x = np.clip(np.asarray(times) * ref.fps, 0.0, F - 1)
    i0 = np.minimum(np.floor(x).astype(int), F - 2)
    a = (x - i0)[:, None]
    q0, q1 = ref.qpos[i0], ref.qpos[i0 + 1]
    qpos = (1 - a) * q0 + a * q1
    # slerp of the root quaternion
    d = np.sum(q0[:, ROOT_QUAT] * q1[:, ROOT_QUAT], axis=1, keepdims=True)
    q1r = np.where(d < 0, -q1[:, ROOT_QUAT], q1[:, ROOT_QUAT])
    d = np.abs(d).clip(max=1.0)
    th = np.arccos(d)
    sin = np.sin(th)
    small = sin < 1e-6
    w0 = np.where(small, 1 - a, np.sin((1 - a) * th) / np.where(small, 1, sin))
    w1 = np.where(small, a, np.sin(a * th) / np.where(small, 1, sin))
    quat = w0 * q0[:, ROOT_QUAT] + w1 * q1r
    qpos[:, ROOT_QUAT] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qvel = (1 - a) * ref.qvel[i0] + a * ref.qvel[i0 + 1]
    return qpos, qvel
