"""A MuJoCo humanoid generated from any skeleton's rest offsets with :class:`mujoco.MjSpec`.

One body per bone (the skeleton's joint frames, offsets in metres), a free joint on the root (the
hips), and per other joint one hinge per rotation channel *in the BVH channel order*, so that the
BVH intrinsic Euler angles map one to one onto hinge angles (MuJoCo composes the hinges of a body
left to right in their order: ``R = R_axis1(q1) R_axis2(q2) R_axis3(q3)``, the BVH convention).
Capsules run from each joint to its children, the feet are boxes with a flat sole. With a skeleton
profile the bodies' masses, centres of mass and inertias come from an anthropometric table
(:mod:`artimo.sim.humanoid.anthropometry`) over the profile's segments (:mod:`artimo.sim.humanoid.segments`);
without one, from the geometry at uniform density scaled to the total mass (:func:`mujoco.mj_setTotalmass`);
and every hinge gets a position actuator (kv = kp/10,
force limit ~0.6 kp, gains from :mod:`artimo.sim.humanoid.gains`, scaled by the body).

The MuJoCo world is z-up (MuJoCo's own convention, so the viewer and cameras behave); the library
is y-up: :data:`Y_UP_TO_MJ` maps y-up vectors to the simulation world.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.sim.constants import REFERENCE_HEIGHT
from artimo.sim.humanoid.config import HumanoidConfig
from artimo.sim.humanoid.gains import actuator_damping, joint_gains, leg_chains
from artimo.sim.humanoid.segments import BodySegment, body_segments, segment_radii, table_masses
from artimo.sim.humanoid.shapes import add_sole, is_head, pair_soles_with_floor, segment_radius
from artimo.sim.humanoid.skeleton_layout import (
    AXES,
    check_skeleton,
    global_rest,
    rigid_indices,
    rotation_order,
    structure,
)
from artimo.sim.humanoid.world import world_spec

if TYPE_CHECKING:
    from artimo.motion.profiles import SkeletonProfile
    from artimo.motion.skeleton import Skeleton

__all__ = ["Y_UP_TO_MJ", "Humanoid", "HumanoidConfig", "build_humanoid", "structure"]

log = logging.getLogger(__name__)

#: Rotation taking y-up library coordinates to the z-up MuJoCo world: (x, y, z) -> (x, -z, y).
Y_UP_TO_MJ = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass
class Humanoid:
    """A compiled humanoid and the map between skeleton joints and MuJoCo coordinates.

    Attributes:
        model: the compiled :class:`mujoco.MjModel`.
        xml: the model as MJCF text (for inspection and the viewer).
        skeleton: the skeleton it was built from.
        root: index of the skeleton joint carrying the free joint; joints above it (``ancestors``)
            are not simulated (their transform is folded into the root pose).
        ancestors: indices of the joints above ``root``.
        body_ids: (J,) MuJoCo body id per skeleton joint, -1 for ancestors.
        hinge_qpos: per skeleton joint, the qpos addresses of its hinges in channel order.
        hinge_dof: per skeleton joint, the dof addresses of its hinges.
        hinge_order: per skeleton joint, the rotation axes of its hinges, e.g. ``"ZXY"``.
        actuated_qpos: (nu,) qpos address driven by each actuator.
        actuated_dof: (nu,) dof address of each actuator.
        feet: skeleton joint indices of the feet (ankles and toes).
        foot_geoms: MuJoCo geom ids of the sole boxes.
        mass: total mass, kg.
        height: the body's size, m: 1.7 m times the leg (hip to ankle) over 0.8 m; gains, caps and
            radii stated for a 1.7 m body scale with it.
        stature: the standing height measured from the skeleton (:func:`artimo.sim.humanoid.segments.standing_height`),
            m; ``height`` without a profile or table.
        segments: the anthropometric segments the masses came from (empty without a profile or table).
        kp: (nu,) position gains, N m/rad.
        rest_local: (J, 3, 3) each joint's local rotation in the stand pose, baked into its body
            frame: the hinges carry the Euler angles (channel order) of ``rest_local^T R_local``,
            which keeps them away from gimbal lock (Bandai's spine sits at X = 85 deg in ZXY).
    """

    model: mujoco.MjModel
    xml: str
    skeleton: Skeleton
    root: int
    ancestors: tuple[int, ...]
    body_ids: np.ndarray
    hinge_qpos: tuple[tuple[int, ...], ...]
    hinge_dof: tuple[tuple[int, ...], ...]
    hinge_order: tuple[str, ...]
    actuated_qpos: np.ndarray
    actuated_dof: np.ndarray
    feet: tuple[int, ...]
    foot_geoms: tuple[int, ...]
    mass: float
    height: float
    kp: np.ndarray
    rest_local: np.ndarray
    stature: float = 0.0
    segments: tuple[BodySegment, ...] = ()

    @property
    def simulated(self) -> np.ndarray:
        """Indices of the skeleton joints that have a body (all but the ancestors), (Js,)."""
        return np.flatnonzero(self.body_ids >= 0)

    @property
    def toes(self) -> tuple[int, ...]:
        """Skeleton indices of the foot joints after each leg's first (the toes)."""
        return tuple(j for j in self.feet if self.skeleton.parents[j] in self.feet)

    @property
    def toe_dofs(self) -> np.ndarray:
        """Dof addresses of the toes' hinges."""
        return np.array([d for j in self.toes for d in self.hinge_dof[j]], dtype=int)

    @property
    def toe_qpos(self) -> np.ndarray:
        """qpos addresses of the toes' hinges (the hinge angles, rad)."""
        return np.array([q for j in self.toes for q in self.hinge_qpos[j]], dtype=int)

    @property
    def weight(self) -> float:
        """Body weight m g, N."""
        return self.mass * float(np.linalg.norm(self.model.opt.gravity))


def build_humanoid(
    skeleton,
    config: HumanoidConfig = HumanoidConfig(),
    *,
    root: str | None = None,
    feet: Sequence[str] | None = None,
    stand_pose: tuple[np.ndarray, np.ndarray] | None = None,
    soles: dict[int, tuple[np.ndarray, float]] | None = None,
    hinge_order: str | None = None,
    profile: SkeletonProfile | None = None,
    rigid: Sequence[str] = (),
) -> Humanoid:
    """Build and compile the humanoid of ``skeleton``.

    Args:
        skeleton: an :class:`artimo.motion.Skeleton` (names, parents, offsets in metres, channels).
        config: geometry, mass, gains.
        root: the joint carrying the free joint (the hips); default from :func:`structure`.
        feet: the foot joints (ankle and toe per leg, e.g. a profile's ``contact_joints``); default:
            the last two joints of the two leg chains ending lowest in ``stand_pose``.
        stand_pose: global rotations (J, 3, 3) and positions (J, 3), y-up metres, of a standing frame;
            it orients the flat soles. Default: the rest pose.
        soles: per foot joint index, the floor normal (3,) in that joint's frame and the joint's
            height above the floor, m, where the foot is planted (:func:`artimo.sim.humanoid.soles.fit_soles`):
            the sole box is laid on that plane instead of the stand pose's.
        hinge_order: the hinge axes of every joint with three rotation channels, e.g. ``"ZXY"`` (a
            profile's); None: each joint's channel order. The reference decomposes the joints' rotations
            in it, so the humanoid and its tracking do not depend on the order a file lists.
        profile: the skeleton's profile: the root, feet and hips (unless given), the head's sphere, and
            the segments whose table masses the bodies get (``config.anthropometry``).
        rigid: joints without hinges, welded to their parents at the stand pose (joints a clip never
            rotates: :func:`artimo.sim.humanoid.skeleton_layout.still_joints`); the reference skips them and a
            filtered motion keeps the template's rotation.

    Raises:
        SimulationError: a skeleton the builder cannot use (too few joints, no two legs, bad offsets,
            unknown channels), or a rigid joint that is not in it or is its root, with what was expected.
    """
    check_skeleton(skeleton)
    hinge_order = _hinge_order(hinge_order)
    names, parents, offsets = list(skeleton.names), list(skeleton.parents), np.asarray(skeleton.offsets, float)
    J = len(names)
    root, feet, hips, head = _roles(skeleton, profile, root, feet)
    r = structure(skeleton, root)
    ancestors, in_tree = _tree(parents, r)
    Rg, pg = global_rest(skeleton, stand_pose)
    chains = leg_chains(
        parents, r, pg, feet=None if feet is None else [names.index(f) if f in names else f for f in feet], hips=hips
    )
    if isinstance(chains, str):
        raise SimulationError(f"{chains}; joints: {names}")
    foot_set = {j for ch in chains for j in ch.feet}
    s = _length_scale(chains, offsets)
    height = REFERENCE_HEIGHT * s
    spec = world_spec(config)
    up_local = np.einsum("jab,a->jb", Rg, np.array([0.0, 1.0, 0.0]))  # world up in each joint's frame
    rest_local, rest_quat = _rest_frames(Rg, parents, r)
    segments = () if profile is None else body_segments(skeleton, profile, in_tree)
    radii = {} if profile is None else segment_radii(segments, skeleton, profile, config)
    bodies = _Bodies(skeleton, config, chains, in_tree, r, s, hinge_order, head, radii, rigid_indices(names, r, rigid))
    for j in range(J):
        bodies.add(spec, j, rest_quat[j], up_local[j], soles)
    stature, use_table = height, profile is not None and config.anthropometry is not None
    if profile is not None and config.anthropometry is not None:
        stature = table_masses(spec, bodies.bodies, skeleton, profile, segments, (pg, rest_local, in_tree), config)
    act_joints = [h for j in range(J) for h in bodies.hinge_names[j]]
    model = _compile(spec, config, act_joints, bodies.foot_geom_names)
    body_ids, hq, hd = _addresses(model, names, in_tree, bodies.hinge_names)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, h) for h in act_joints]
    act_q, act_d = (np.array([adr[i] for i in jids], dtype=int) for adr in (model.jnt_qposadr, model.jnt_dofadr))
    kp = joint_gains(model, skeleton, body_ids, chains, r, act_joints, config.gains, mass=config.total_mass,
                     height=height)
    _set_actuators(model, kp, act_d, config)
    spec_xml = spec.to_xml()
    foot_geoms = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in bodies.foot_geom_names)
    log.debug("humanoid: %d bodies, %d hinges, %.1f kg, size %.2f m, stature %.2f m", model.nbody - 1,
              len(act_joints), float(np.sum(model.body_mass)), height, stature)
    return Humanoid(
        model=model, xml=spec_xml, skeleton=skeleton, root=r, ancestors=tuple(ancestors), body_ids=body_ids,
        hinge_qpos=tuple(hq), hinge_dof=tuple(hd), hinge_order=tuple(bodies.orders), actuated_qpos=act_q,
        actuated_dof=act_d, feet=tuple(sorted(foot_set)), foot_geoms=foot_geoms,
        mass=float(np.sum(model.body_mass)), height=height, kp=kp, rest_local=rest_local, stature=stature,
        segments=segments if use_table else (),
    )


def _hinge_order(order: str | None) -> str | None:
    """``order`` in capitals; None stays None. Raises :class:`SimulationError` unless it has X, Y and Z."""
    if order is not None and sorted(order.upper()) != ["X", "Y", "Z"]:
        raise SimulationError(f"hinge_order {order!r}: expected the three axes X, Y, Z in some order")
    return None if order is None else order.upper()


def _roles(skeleton, profile: SkeletonProfile | None, root: str | None, feet: Sequence[str] | None):
    """The root and feet (given, else the profile's), the hips' and the head's indices (None without a
    profile) of ``skeleton``; checks the profile fits."""
    if profile is None:
        return root, feet, (), None
    profile.check(skeleton)
    hips = (skeleton.index(profile.left_hip), skeleton.index(profile.right_hip))
    return (profile.root if root is None else root, profile.contact_joints if feet is None else feet, hips,
            skeleton.index(profile.head))


def _tree(parents: list[int], r: int) -> tuple[list[int], np.ndarray]:
    """The joints above the root ``r`` (nearest first) and which joints hang below it, (J,) bool."""
    ancestors = []
    a = parents[r]
    while a >= 0:
        ancestors.append(a)
        a = parents[a]
    in_tree = np.zeros(len(parents), bool)
    in_tree[r] = True
    for j in range(len(parents)):
        if parents[j] >= 0 and in_tree[parents[j]]:
            in_tree[j] = True
    return ancestors, in_tree


def _length_scale(chains, offsets: np.ndarray) -> float:
    """The body's length scale against the reference body (hip to ankle 0.8 m).

    Raises:
        SimulationError: legs shorter than 0.2 m (not a human-sized skeleton in metres).
    """
    leg_len = float(np.mean([ch.length(offsets) for ch in chains]))
    if leg_len < 0.2:
        raise SimulationError(f"legs are {leg_len:.3f} m long; expected a human-sized skeleton in metres")
    return leg_len / 0.8  # length scale against a 1.7 m body (hip to ankle 0.8 m)


def _rest_frames(Rg: np.ndarray, parents: list[int], r: int) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's local rotation in the stand pose (J, 3, 3) (identity for the root and above) and
    its quaternion (J, 4), w x y z, from the global rotations ``Rg`` (J, 3, 3)."""
    J = len(parents)
    rest_local = np.tile(np.eye(3), (J, 1, 1))
    for j in range(J):
        if parents[j] >= 0 and j != r:
            rest_local[j] = Rg[parents[j]].T @ Rg[j]
    rest_quat = np.zeros((J, 4))
    for j in range(J):
        mujoco.mju_mat2Quat(rest_quat[j], rest_local[j].flatten())
    return rest_local, rest_quat


class _Bodies:
    """Adds the skeleton's bodies to a spec, one joint at a time in index order (parents first), and
    keeps what the model's addresses are later found by."""

    def __init__(self, skeleton, config: HumanoidConfig, chains, in_tree: np.ndarray, r: int, s: float,
                 hinge_order: str | None = None, head: int | None = None, radii: dict | None = None,
                 rigid: frozenset[int] = frozenset()) -> None:
        self.skeleton, self.config, self.chains, self.in_tree, self.r, self.s = skeleton, config, chains, in_tree, r, s
        self.hinge_order, self.head, self.radii, self.rigid = hinge_order, head, radii or {}, rigid
        self.names = list(skeleton.names)
        self.parents = list(skeleton.parents)
        self.offsets = np.asarray(skeleton.offsets, dtype=float)
        self.foot_set = {j for ch in chains for j in ch.feet}
        self.bodies: dict[int, mujoco.MjsBody] = {}
        self.orders: list[str] = []
        self.hinge_names: list[list[str]] = [[] for _ in self.names]
        self.foot_geom_names: list[str] = []
        self.role_of = {}
        for ch in chains:
            for k, j in enumerate(ch.joints[ch.hip:]):
                self.role_of[j] = "thigh" if k == 0 else "shin"

    def add(self, spec: mujoco.MjSpec, j: int, rest_quat: np.ndarray, up: np.ndarray,
            soles: dict[int, tuple[np.ndarray, float]] | None) -> None:
        """Joint ``j``'s body (the free joint on the root, hinges in channel order elsewhere, none on a rigid
        joint) and its geoms."""
        names, parents, config, s = self.names, self.parents, self.config, self.s
        order = rotation_order(self.skeleton.channels[j], names[j], is_root=not self.in_tree[j] or j == self.r)
        self.orders.append(self.hinge_order if self.hinge_order and len(order) == 3 else order)
        if not self.in_tree[j]:
            return
        if j == self.r:
            body = spec.worldbody.add_body(name=names[j])
            body.add_freejoint(name="root")
        else:
            body = self.bodies[parents[j]].add_body(
                name=names[j], pos=self.offsets[j].tolist(), quat=rest_quat.tolist()
            )
            arm = config.leg_armature if j in self.role_of and config.leg_armature is not None else config.armature
            for axis in "" if j in self.rigid else self.orders[j]:
                hname = f"{names[j]}_{axis.lower()}"
                body.add_joint(name=hname, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(AXES[axis]),
                               armature=arm * s**5, damping=config.joint_damping * s**4)
                self.hinge_names[j].append(hname)
        self.bodies[j] = body
        self._add_geoms(body, j, up, soles)

    def _add_geoms(self, body: mujoco.MjsBody, j: int, up: np.ndarray,
                   soles: dict[int, tuple[np.ndarray, float]] | None) -> None:
        """A sole box on a foot joint, else a capsule to each child, else a head or hand sphere."""
        parents, offsets, config, s, chains = self.parents, self.offsets, self.config, self.s, self.chains
        kids = [c for c in range(len(parents)) if parents[c] == j]
        if j in self.foot_set:
            up_j, bottom_j = up, None
            if soles and j in soles:
                up_j, bottom_j = np.asarray(soles[j][0], float), float(soles[j][1])
            add_sole(body, j, kids, offsets, up_j, config, s, self.names, self.foot_geom_names, parents,
                     self.foot_set, bottom_j)
            return
        segs = [c for c in kids if np.linalg.norm(offsets[c]) > 0.02 * s]
        if not segs:
            head = j == self.head if self.head is not None else len(kids) == 0 and is_head(j, parents, chains)
            rad = (config.radius_head if head else config.radius_hand) * s
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[rad, 0, 0], contype=2, conaffinity=1,
                          rgba=[0.85, 0.65, 0.5, 1.0])
            return
        for c in segs:
            rad = self.radii.get((j, c)) or segment_radius(j, c, self.role_of, chains, parents, self.r, config)
            rad *= s
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *offsets[c].tolist()],
                          size=[rad, 0, 0], contype=2, conaffinity=1, rgba=[0.35, 0.5, 0.75, 1.0])


def _compile(spec: mujoco.MjSpec, config: HumanoidConfig, act_joints: list[str],
             foot_geom_names: list[str]) -> mujoco.MjModel:
    """Add a position actuator per hinge (gains set later), pair the soles with the floor, compile, set
    the total mass.

    Raises:
        SimulationError: MuJoCo cannot compile the spec.
    """
    for h in act_joints:
        act = spec.add_actuator(name=h, target=h, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=1.0, kv=0.1)
    if config.sole_friction_solref is not None:
        pair_soles_with_floor(spec, foot_geom_names, "floor", config)
    try:
        model = spec.compile()
    except Exception as exc:
        raise SimulationError(f"MuJoCo could not compile the humanoid: {exc}") from exc
    mujoco.mj_setTotalmass(model, config.total_mass)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model


def _addresses(model: mujoco.MjModel, names: list[str], in_tree: np.ndarray, hinge_names: list[list[str]]
               ) -> tuple[np.ndarray, list[tuple[int, ...]], list[tuple[int, ...]]]:
    """Per skeleton joint: its body id (-1 above the root), its hinges' qpos and dof addresses."""
    body_ids = np.full(len(names), -1, dtype=int)
    hq, hd = [], []
    for j in range(len(names)):
        if in_tree[j]:
            body_ids[j] = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names[j])
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, h) for h in hinge_names[j]]
        hq.append(tuple(int(model.jnt_qposadr[i]) for i in ids))
        hd.append(tuple(int(model.jnt_dofadr[i]) for i in ids))
    return body_ids, hq, hd


def _set_actuators(model: mujoco.MjModel, kp: np.ndarray, act_d: np.ndarray, config: HumanoidConfig) -> None:
    """Write the position gains ``kp`` (nu,), N m/rad, their damping and force limits into ``model``."""
    kv = actuator_damping(model, kp, act_d, config.gains.kv_ratio, config.damping_ratio_cap)
    model.actuator_gainprm[:, 0] = kp
    model.actuator_biasprm[:, 1] = -kp
    model.actuator_biasprm[:, 2] = -kv
    model.actuator_forcelimited[:] = 1
    model.actuator_forcerange[:, 0] = -config.gains.force_limit_ratio * kp
    model.actuator_forcerange[:, 1] = config.gains.force_limit_ratio * kp
