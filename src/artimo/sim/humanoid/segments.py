"""The body segments of a skeleton (head, trunk, arms, hands, legs, feet) from its profile's roles, its
standing height, and each body's mass, centre of mass and inertia from an anthropometric table.

Segments (:func:`body_segments`), by the profile's joints: per side the *thigh* is the hip joint's body,
the *shank* the bodies after it down to the ankle, the *foot* the ankle and everything below it; the
*upper arm* the shoulder joint's body, the *forearm* those after it down to the hand, the *hand* the hand
joint and everything below it; the *head* the head joint, everything below it and the single chain
above it up to the joint where the shoulders branch off (the table's head runs from the vertex to the
seventh cervical vertebra: it takes the neck); the *trunk* every other simulated joint.

Standing height (:func:`standing_height`), the body standing straight with its feet flat: the lowest
foot joint to the top of the head,

    H = ankle + leg + pelvis + spine + head_top

``leg`` the mean path length of the bones from the hip joint to the ankle, ``spine`` that from the root
to the head joint (both pose-free), ``ankle`` the mean height of each ankle above the lower of its foot
joints and ``pelvis`` the mean drop of the hip joints below the root along the trunk (root to head),
both in the stand pose; ``head_top`` the head's End Site when it has one of at least 2 cm, else the
table's head length (vertex to C7, a fraction of H) less the head joint's bone (its parent taken as C7),
which makes ``H = (ankle + leg + pelvis + spine - head bone) / (1 - head fraction)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.errors import SimulationError
from artimo.motion.profiles import SkeletonProfile
from artimo.sim.humanoid.anthropometry import AnthropometricTable, table_for

__all__ = [
    "MIN_BODY_MASS",
    "BodySegment",
    "body_segments",
    "geometry_inertials",
    "segment_inertials",
    "segment_radii",
    "set_inertials",
    "standing_height",
    "table_masses",
]

#: Mass of a body that carries none of its segment's (a finger or thumb leaf, a zero-length hand joint),
#: kg: MuJoCo needs some on a body with hinges. Taken out of its segment's mass.
MIN_BODY_MASS = 1e-4
_END_SITE_MIN = 0.02  # m: a shorter head End Site is a marker, not the top of the head


@dataclass(frozen=True)
class BodySegment:
    """One anthropometric segment of a skeleton.

    Attributes:
        name: e.g. ``"thigh_l"``, ``"head"``, ``"trunk"``.
        kind: its table row (:data:`artimo.sim.humanoid.anthropometry.SEGMENT_KINDS`).
        joints: skeleton joint indices whose bodies make it up.
        carriers: the joints whose bodies carry its mass (the others get :data:`MIN_BODY_MASS`).
        bone: for a limb segment of one carrier, the joint at its distal end (the bone is that joint's
            offset), the carrier itself for a hand (along the bone into it); None: the mass is spread over
            the carriers by their collision geometry.
    """

    name: str
    kind: str
    joints: tuple[int, ...]
    carriers: tuple[int, ...]
    bone: int | None


def _path(parents, top: int, bottom: int, what: str) -> list[int]:
    """Joint indices from ``top`` down to ``bottom`` (both included)."""
    path = [bottom]
    while path[-1] != top:
        p = parents[path[-1]]
        if p < 0:
            raise SimulationError(f"{what}: joint {bottom} is not below joint {top}")
        path.append(p)
    return path[::-1]


def _subtree(parents, j: int) -> list[int]:
    out = [j]
    for c in range(j + 1, len(parents)):
        if parents[c] in out:
            out.append(c)
    return out


def _limb(name: str, kinds: tuple[str, str, str], path: list[int], end: list[int]) -> list[BodySegment]:
    """The three segments of a limb: ``path`` from its first joint to its end joint, ``end`` the end's subtree."""
    upper, lower = path[0], path[1:-1]
    out = [BodySegment(f"{kinds[0]}_{name}", kinds[0], (upper,), (upper,), path[1])]
    if lower:
        single = len(lower) == 1
        out.append(BodySegment(f"{kinds[1]}_{name}", kinds[1], tuple(lower), tuple(lower),
                               path[-1] if single else None))
    carriers = [end[0]] if kinds[2] == "hand" else end  # a hand's fingers and thumb carry none of it
    out.append(BodySegment(f"{kinds[2]}_{name}", kinds[2], tuple(end), tuple(carriers),
                           end[0] if kinds[2] == "hand" else None))
    return out


def body_segments(skeleton, profile: SkeletonProfile, simulated: np.ndarray) -> tuple[BodySegment, ...]:
    """The segments of ``skeleton`` by ``profile``'s roles (see the module); ``simulated`` (J,) bool marks
    the joints that have a body (the trunk takes those no other segment has).

    Raises:
        SimulationError: the profile does not fit the skeleton.
    """
    profile.check(skeleton)
    names, parents = list(skeleton.names), list(skeleton.parents)
    ix = {n: i for i, n in enumerate(names)}
    ankles = {ix[profile.left_hip]: ix[profile.contact_joints[0]], ix[profile.right_hip]: ix[profile.contact_joints[2]]}
    segs: list[BodySegment] = []
    for side, hip, shoulder, hand in (("l", profile.left_hip, profile.left_shoulder, profile.left_hand),
                                      ("r", profile.right_hip, profile.right_shoulder, profile.right_hand)):
        ankle = ankles[ix[hip]]
        segs += _limb(side, ("thigh", "shank", "foot"), _path(parents, ix[hip], ankle, "leg"),
                      _subtree(parents, ankle))
        segs += _limb(side, ("upper_arm", "forearm", "hand"), _path(parents, ix[shoulder], ix[hand], "arm"),
                      _subtree(parents, ix[hand]))
    head = ix[profile.head]
    neck = []
    p = parents[head]
    while p >= 0 and sum(1 for q in parents if q == p) == 1 and p != ix[profile.root]:
        neck.append(p)
        p = parents[p]
    head_joints = [*neck[::-1], *_subtree(parents, head)]
    segs.append(BodySegment("head", "head", tuple(head_joints), tuple(head_joints), None))
    taken = {j for s in segs for j in s.joints}
    trunk = tuple(j for j in range(len(names)) if simulated[j] and j not in taken)
    segs.append(BodySegment("trunk", "trunk", trunk, trunk, None))
    return tuple(BodySegment(s.name, s.kind, tuple(j for j in s.joints if simulated[j]),
                             tuple(j for j in s.carriers if simulated[j]), s.bone) for s in segs)


def standing_height(skeleton, profile: SkeletonProfile, positions: np.ndarray, table: AnthropometricTable) -> float:
    """The standing height, m, of ``skeleton`` (see the module): ``positions`` (J, 3) y-up metres of the
    stand pose (for the feet and the pelvis); lengths along the bones otherwise."""
    names, parents = list(skeleton.names), list(skeleton.parents)
    off = np.asarray(skeleton.offsets, dtype=float)
    pos = np.asarray(positions, dtype=float)
    ix = {n: i for i, n in enumerate(names)}
    root, head = ix[profile.root], ix[profile.head]

    def path_len(top: int, bottom: int) -> float:
        return float(sum(np.linalg.norm(off[j]) for j in _path(parents, top, bottom, "height")[1:]))

    c = [ix[n] for n in profile.contact_joints]
    hips = (ix[profile.left_hip], ix[profile.right_hip])
    leg = np.mean([path_len(h, a) for h, a in zip(hips, (c[0], c[2]), strict=True)])
    feet = ((c[0], *_subtree(parents, c[0])), (c[2], *_subtree(parents, c[2])))
    ankle = np.mean([pos[f[0], 1] - min(pos[j, 1] for j in f) for f in feet])
    axis = pos[head] - pos[root]
    axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
    pelvis = np.mean([float((pos[root] - pos[h]) @ axis) for h in hips])
    body = float(ankle + leg + pelvis + path_len(root, head))
    ends = [float(np.linalg.norm(o)) for j, o in skeleton.end_sites if j == head]
    if ends and max(ends) >= _END_SITE_MIN:
        return body + max(ends)
    f = table.length_fraction("head")
    return max(body, (body - float(np.linalg.norm(off[head]))) / (1.0 - f))


def _rod_inertia(mass: float, axis: np.ndarray, length: float, row) -> np.ndarray:
    """(3, 3) inertia about the centre of mass of a segment along unit ``axis``: the table's radii of
    gyration (the two across the segment averaged: the body frames do not say which is sagittal)."""
    r_perp = 0.5 * (row.r_sagittal_pct + row.r_transverse_pct) / 100.0 * length
    r_long = row.r_longitudinal_pct / 100.0 * length
    aa = np.outer(axis, axis)
    return mass * (r_perp**2 * (np.eye(3) - aa) + r_long**2 * aa)


def segment_inertials(
    segments: tuple[BodySegment, ...],
    skeleton,
    rest_local: np.ndarray,
    geometry: tuple[np.ndarray, np.ndarray, np.ndarray],
    table: AnthropometricTable,
    total_mass: float,
    stature: float,
) -> dict[int, tuple[float, np.ndarray, np.ndarray]]:
    """Per simulated joint, its body's mass (kg), centre of mass (3,) and inertia about it (3, 3), in the
    body frame.

    Args:
        segments: from :func:`body_segments`.
        skeleton: the skeleton (offsets in metres).
        rest_local: (J, 3, 3) each joint's stand-pose rotation in its parent's frame (the body frames).
        geometry: per joint the collision geometry's mass (J,), centre of mass (J, 3) and inertia
            (J, 3, 3) at uniform density (spreads a segment of several bodies over them).
        table: the anthropometric table.
        total_mass: body mass, kg.
        stature: standing height, m (lengths the skeleton lacks: the hand's).
    """
    off = np.asarray(skeleton.offsets, dtype=float)
    g_mass, g_com, g_inertia = geometry
    out: dict[int, tuple[float, np.ndarray, np.ndarray]] = {}
    for seg in segments:
        row = table.rows[seg.kind]
        m_seg = total_mass * table.mass_fraction(seg.kind)
        carriers = [j for j in seg.carriers if seg.bone is not None or float(g_mass[j]) > 0]
        if not carriers:
            raise SimulationError(f"segment {seg.name!r} has no simulated body with geometry to carry its mass")
        idle = [j for j in seg.joints if j not in carriers]
        for j in idle:
            out[j] = (MIN_BODY_MASS, np.zeros(3), MIN_BODY_MASS * 1e-4 * np.eye(3))
        m_seg -= MIN_BODY_MASS * len(idle)
        if seg.bone is not None and len(carriers) == 1:
            j = carriers[0]
            if seg.bone == j:  # a hand: along the bone into it, the table's length
                vec, length = rest_local[j].T @ off[j], table.length_fraction(seg.kind) * stature
            else:
                vec = off[seg.bone]
                length = float(np.linalg.norm(vec))
            axis = vec / max(float(np.linalg.norm(vec)), 1e-9)
            out[j] = (m_seg, axis * row.com_pct / 100.0 * length, _rod_inertia(m_seg, axis, length, row))
            continue
        weights = np.array([float(g_mass[j]) for j in carriers])
        weights = weights / weights.sum()
        for j, w in zip(carriers, weights, strict=True):
            ratio = m_seg * w / float(g_mass[j])
            out[j] = (m_seg * w, np.asarray(g_com[j], float), np.asarray(g_inertia[j], float) * ratio)
    return out


def geometry_inertials(spec: mujoco.MjSpec, names: list[str], in_tree: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint, its body's mass (J,), centre of mass (J, 3) and inertia (J, 3, 3) in the body frame from
    its collision geometry at uniform density (0 for joints without a body)."""
    model = spec.compile()
    J = len(names)
    mass, com, inertia = np.zeros(J), np.zeros((J, 3)), np.zeros((J, 3, 3))
    for j in np.flatnonzero(in_tree):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names[j])
        flat = np.zeros(9)
        mujoco.mju_quat2Mat(flat, model.body_iquat[b])
        R = flat.reshape(3, 3)
        mass[j], com[j] = model.body_mass[b], model.body_ipos[b]
        inertia[j] = R @ np.diag(model.body_inertia[b]) @ R.T
    return mass, com, inertia


def set_inertials(bodies: dict, inertials: dict[int, tuple[float, np.ndarray, np.ndarray]]) -> None:
    """Give each spec body (``bodies``: joint index to :class:`mujoco.MjsBody`) its explicit mass, centre
    of mass and full inertia from ``inertials`` (:func:`segment_inertials`)."""
    for j, (m, com, inertia) in inertials.items():
        b = bodies[j]
        b.explicitinertial, b.mass, b.ipos = True, float(m), com.tolist()
        b.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]


def segment_radii(segments: tuple[BodySegment, ...], skeleton, profile: SkeletonProfile, config) -> dict:
    """Capsule radii (for a 1.7 m body) by segment, keyed by (joint, child): the arms' bones (and the
    clavicle into each shoulder) ``radius_arm``, the forearms' ``radius_forearm``, the neck's
    ``radius_neck``, the bones inside a hand ``radius_hand``. Others keep the structural guess of
    :func:`artimo.sim.humanoid.shapes.segment_radius`, which takes an arm ending in fingers and a
    thumb (several leaves) for the trunk."""
    parents = list(skeleton.parents)
    kind = {j: s.kind for s in segments for j in s.joints}
    shoulders = {skeleton.index(profile.left_shoulder), skeleton.index(profile.right_shoulder)}
    head = skeleton.index(profile.head)
    by_kind = {"upper_arm": config.radius_arm, "forearm": config.radius_forearm, "hand": config.radius_hand}
    out = {}
    for c, j in enumerate(parents):
        if j < 0 or j not in kind:
            continue
        if kind[j] in by_kind:
            out[(j, c)] = by_kind[kind[j]]
        elif kind[j] == "head" and j != head:
            out[(j, c)] = config.radius_neck
        elif c in shoulders:
            out[(j, c)] = config.radius_arm
    return out


def table_masses(spec: mujoco.MjSpec, bodies: dict, skeleton, profile: SkeletonProfile,
                 segments: tuple[BodySegment, ...], stand: tuple[np.ndarray, np.ndarray, np.ndarray], config) -> float:
    """Give the spec's ``bodies`` (joint index to :class:`mujoco.MjsBody`, geoms added) their masses,
    centres of mass and inertias from ``config.anthropometry``'s table over ``segments``, for
    ``config.total_mass``; ``stand`` is the stand pose's positions (J, 3), the joints' rest rotations in
    their parents' frames (J, 3, 3) and which joints have a body (J,). Returns the standing height, m."""
    positions, rest_local, in_tree = stand
    table = table_for(config.anthropometry)
    stature = standing_height(skeleton, profile, positions, table)
    geometry = geometry_inertials(spec, list(skeleton.names), in_tree)
    inertials = segment_inertials(segments, skeleton, rest_local, geometry, table, config.total_mass, stature)
    set_inertials(bodies, inertials)
    return stature

