"""Left/right mirroring of motions across the world YZ plane (x -> -x), from a symmetry map.

Rest frames need not be symmetric (Bandai bones point along local X and its zero pose is not a
T-pose), so mirroring does not flip quaternion components. Instead, with ``M = diag(-1, 1, 1)`` and
``s`` the symmetry map:

- world positions reflect and swap sides: ``P'_{s(j)} = M P_j``;
- global rotations: ``G'_{s(j)} = M G_j M K_j`` with a fixed per-joint correction rotation ``K_j``
  chosen so that bone directions map correctly, ``K_j o_{s(c)} = M o_c`` for the children ``c``
  (least squares, Kabsch); where the children leave the twist free (one child, or none) it is
  resolved by the rig's convention (a behaviour-mirrored rig like Bandai's: ``K = -M``, equal local
  rotations on both sides; a T-pose rig with world-aligned frames like CMU's: ``K = I``; or the
  correction of a neighbouring joint), and optionally checked against a reference pose from data
  (:func:`mirror_corrections`);
- local rotations and translations follow: ``R'_{s(j)} = K_p^T M R_j M K_j``,
  ``t'_{s(j)} = K_p^T M t_j`` (``p`` the parent; the root uses ``K_p = I``).

The corrections satisfy ``K_{s(j)} = M K_j^T M``, which makes mirroring an exact involution. Compute
them once per data set (``mirror_corrections(skeleton, profile)``, optionally with reference takes)
and pass them to :func:`mirror_motion`, so every take of a rig is mirrored the same way. On the
Bandai data the data-free corrections equal the data-resolved ones, and mirrored takes have mean
local joint rotations within 1-6 degrees of the real ones (lower arms 17, hips 24: heading).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from artimo.errors import ProfileError
from artimo.motion.motion import Motion
from artimo.motion.profiles import SkeletonProfile
from artimo.motion.rotations import matrix_from_quat, quat_from_matrix
from artimo.motion.skeleton import Skeleton

__all__ = ["MIRROR_X", "mirror_corrections", "mirror_motion", "mirror_positions", "reference_pose"]

MIRROR_X = np.diag([-1.0, 1.0, 1.0])
"""The world reflection ``x -> -x`` (across the YZ plane)."""


def _polar(h: np.ndarray) -> np.ndarray:
    """The rotation maximizing ``tr(K^T h)`` (Kabsch with the determinant fixed to +1)."""
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _check_map(skeleton: Skeleton, perm: tuple[int, ...], name: str) -> None:
    if perm[0] != 0:
        raise ProfileError(f"profile {name!r}: the root joint {skeleton.names[0]!r} must map to itself")
    for j in range(1, skeleton.num_joints):
        p, sj = skeleton.parents[j], perm[j]
        if perm[p] != skeleton.parents[sj]:
            raise ProfileError(
                f"profile {name!r}: symmetry pairs must preserve the hierarchy, but {skeleton.names[j]!r} "
                f"(parent {skeleton.names[p]!r}) maps to {skeleton.names[sj]!r} "
                f"(parent {skeleton.names[skeleton.parents[sj]]!r})"
            )


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A rotation taking unit vector ``a`` to unit vector ``b`` (180 degrees about some normal if opposite)."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:
        n = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        n /= np.linalg.norm(n)
        return 2.0 * np.outer(n, n) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _about(axis: np.ndarray, phi: float) -> np.ndarray:
    ax = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(phi) * ax + (1.0 - np.cos(phi)) * ax @ ax


def _cube_rotations() -> np.ndarray:
    """The 24 rotations that permute the coordinate axes with signs: ``(24, 3, 3)``."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            r = np.zeros((3, 3))
            r[range(3), perm] = signs
            if np.linalg.det(r) > 0:
                mats.append(r)
    return np.array(mats)


def _constraints(skeleton: Skeleton, perm: tuple[int, ...], j: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit bone directions ``o_{s(c)}`` (sources) and ``M o_c`` (targets) of joint ``j``'s children."""
    sources, targets = [], []
    for c in skeleton.children(j):
        if j == 0 and skeleton.has_position(c):
            continue  # a floating body under a static root: its offset is a placement, not a bone
        o_c, o_sc = skeleton.offsets[c], skeleton.offsets[perm[c]]
        n_c, n_sc = np.linalg.norm(o_c), np.linalg.norm(o_sc)
        if n_c < 1e-9 or n_sc < 1e-9:
            continue
        sources.append(o_sc / n_sc)
        targets.append(MIRROR_X @ (o_c / n_c))
    return np.reshape(sources, (-1, 3)), np.reshape(targets, (-1, 3))


def _fit(sources: np.ndarray, targets: np.ndarray, h_ref: np.ndarray) -> tuple[np.ndarray, int]:
    """The rotation K with ``K s_i = t_i`` (least squares when over-determined) that, where the
    pairs leave freedom, maximizes ``tr(K^T h_ref)``; also the rank (0, 1, 2+) of the sources."""
    if len(sources) == 0:
        return _polar(h_ref), 0
    if np.linalg.matrix_rank(sources, tol=1e-6) >= 2:
        return _polar(targets.T @ sources), 2
    # one direction: K = R_b(phi) K0, choose the twist phi about the target direction
    k0 = _rotation_between(sources[0], targets[0])
    axis = targets[0]

    def f(phi: float) -> float:
        return float(np.trace((_about(axis, phi) @ k0).T @ h_ref))

    f0, f1, f2 = f(0.0), f(0.5 * np.pi), f(np.pi)
    cos_c, sin_c = 0.5 * (f0 - f2), f1 - 0.5 * (f0 + f2)
    phi = float(np.arctan2(sin_c, cos_c)) if abs(cos_c) + abs(sin_c) > 1e-12 else 0.0
    return _about(axis, phi) @ k0, 1


def _convention(
    skeleton: Skeleton, k: np.ndarray, j: int, sj: int, sources: np.ndarray, targets: np.ndarray
) -> np.ndarray | None:
    """The first of the usual rig conventions that maps joint ``j``'s bones within 2 degrees: for the
    root the identity (a static root stays static); else the correction of a child fixed by its own
    bones, the parent's, ``-M`` (a "behaviour"-mirrored rig: right bones are the negated left ones,
    equal local rotations mirror each other, as in the Bandai rig) and the identity (frames mirrored
    as orientations, as in a world-aligned T-pose rig such as CMU). None if none fits."""
    m = MIRROR_X
    if j == 0:
        cands = [np.eye(3)]
    else:
        cands = [k[c] for c in skeleton.children(j) if not np.isnan(k[c]).any()]
        cands += [k[skeleton.parents[j]], -m, np.eye(3)]
    for cand in cands:
        if (
            len(sources)
            and (np.einsum("ab,nb,na->n", cand, sources, targets) < np.cos(np.radians(2.0))).any()
        ):
            continue
        if sj == j and np.abs(m @ cand @ m @ cand - np.eye(3)).max() > 1e-9:
            continue  # a self-symmetric joint needs (M K)^2 = I
        return cand.copy()
    return None


def reference_pose(motions: Motion | Sequence[Motion], profile: SkeletonProfile) -> np.ndarray:
    """The typical pose of one or more motions: chordal mean ``(J, 3, 3)`` of the global rotations
    of all their frames, with each frame's heading (the yaw of the facing direction from the hips
    and shoulders) removed."""
    motions = [motions] if isinstance(motions, Motion) else list(motions)
    if not motions:
        raise ProfileError("reference_pose: expected at least one motion")
    sk = motions[0].skeleton
    total = np.zeros((sk.num_joints, 3, 3))
    for motion in motions:
        g, p = motion.global_transforms()
        across = (
            p[:, sk.index(profile.right_hip)]
            - p[:, sk.index(profile.left_hip)]
            + p[:, sk.index(profile.right_shoulder)]
            - p[:, sk.index(profile.left_shoulder)]
        )
        forward = np.cross(across, [0.0, 1.0, 0.0])
        theta = np.arctan2(forward[:, 0], forward[:, 2])  # heading about +Y
        c, s = np.cos(theta), np.sin(theta)
        unyaw = np.zeros((len(theta), 3, 3))  # R_y(-theta)
        unyaw[:, 0, 0], unyaw[:, 0, 2], unyaw[:, 1, 1], unyaw[:, 2, 0], unyaw[:, 2, 2] = c, -s, 1.0, s, c
        total += (unyaw[:, None] @ g).sum(axis=0)
    return np.stack([_polar(total[j]) for j in range(sk.num_joints)])


def mirror_corrections(
    skeleton: Skeleton,
    profile: SkeletonProfile,
    reference: Motion | Sequence[Motion] | np.ndarray | None = None,
) -> np.ndarray:
    """The per-joint correction rotations ``K (J, 3, 3)`` (see the module docstring).

    Bone directions are matched exactly where the skeleton is symmetric (least squares otherwise).
    The remaining freedom (twist about a single bone, or all three axes for a joint whose children
    carry no bone) is resolved in two steps. First, without data: the first of a few usual rig
    conventions that maps the bones (see :func:`_convention`; for Bandai this gives natural
    mirrored rotations), else the rotation closest to the parent's correction. Then, given a
    ``reference`` (one or more motions, whose heading-free mean pose is used, see
    :func:`reference_pose`, or global rotations ``(J, 3, 3)`` of a typical pose), the twist of
    every joint but the root (which carries the heading) is turned by a multiple of 90 degrees (180
    for self-symmetric joints; one of the 24 axis-permuting rotations for joints without bones
    below) so that the mirrored reference pose's joint frames come closest to the reference's own
    frames on the other side. Snapping to these few candidates makes the
    result the same for every take of a rig (rigs differ between sides by such turns) and keeps
    ``K_{s(j)} = M K_j^T M`` exact, which makes mirroring an involution.

    Raises :class:`ProfileError` if the profile does not match or its pairs break the hierarchy.
    """
    perm = profile.symmetry_map(skeleton)
    _check_map(skeleton, perm, profile.name)
    m = MIRROR_X
    if reference is None or isinstance(reference, np.ndarray):
        ref = reference
    else:
        ref = reference_pose(reference, profile)
    j_count = skeleton.num_joints
    k = np.full((j_count, 3, 3), np.nan)
    cons = [_constraints(skeleton, perm, j) for j in range(j_count)]
    ranks = [0 if len(src) == 0 else min(2, int(np.linalg.matrix_rank(src, tol=1e-6))) for src, _ in cons]
    # pass 1: joints whose bones fix the correction
    for j in range(j_count):
        if perm[j] >= j and ranks[j] >= 2:
            k[j] = _polar(cons[j][1].T @ cons[j][0])
            k[perm[j]] = m @ k[j].T @ m
    # pass 2: the others, from a short list of rig conventions, else the rest-pose rule
    for j in range(j_count):
        sj = perm[j]
        if sj < j or ranks[j] >= 2:
            continue
        sources, targets = cons[j]
        k_j = _convention(skeleton, k, j, sj, sources, targets)
        rank = ranks[j]
        if k_j is None:
            h_rest = (np.eye(3) if j == 0 else k[skeleton.parents[j]]) + 0.5 * np.eye(3)
            if sj == j:
                h_rest = 0.5 * (h_rest + m @ h_rest.T @ m)  # keeps K = M K^T M for self-symmetric joints
            k_j, rank = _fit(sources, targets, h_rest)
        if ref is not None and rank < 2 and j != 0:
            h_ref = m @ ref[j].T @ m @ ref[sj]
            if rank == 1:
                step = np.pi if sj == j else 0.5 * np.pi
                cands = np.array([_about(targets[0], i * step) @ k_j for i in range(round(2 * np.pi / step))])
            else:
                cands = k_j @ _cube_rotations()
                if sj == j:
                    ok = np.abs(cands - m @ np.swapaxes(cands, -1, -2) @ m).max(axis=(1, 2)) < 1e-9
                    cands = cands[ok]
            scores = np.einsum("kab,ab->k", cands, h_ref)
            k_j = cands[int(np.argmax(scores))]
        k[j] = k_j
        if sj != j:
            k[sj] = m @ k[j].T @ m
    return k


def mirror_positions(positions: np.ndarray, skeleton: Skeleton, profile: SkeletonProfile) -> np.ndarray:
    """World positions ``(F, J, 3)`` reflected across the YZ plane with left and right swapped."""
    perm = np.asarray(profile.symmetry_map(skeleton))
    return (np.asarray(positions) @ MIRROR_X)[:, perm]


def mirror_motion(motion: Motion, profile: SkeletonProfile, corrections: np.ndarray | None = None) -> Motion:
    """The left/right mirror image of ``motion`` across the world YZ plane.

    Forward kinematics of the result equals the reflected, left/right-swapped positions of the input
    (exactly for joints with position channels; to the skeleton's asymmetry for joints without, whose
    translations stay their rest offsets). ``mirror_motion(mirror_motion(m)) == m``.

    Args:
        motion: F frames on a skeleton that ``profile`` matches.
        profile: gives the symmetry pairs.
        corrections: ``(J, 3, 3)`` from :func:`mirror_corrections`; None computes them with this
            motion as the reference. For a data set, compute them once and pass them to every take.
    """
    sk = motion.skeleton
    perm = np.asarray(profile.symmetry_map(sk))
    k = mirror_corrections(sk, profile, motion) if corrections is None else np.asarray(corrections)
    m = MIRROR_X
    parents = np.asarray(sk.parents)
    k_parent = np.where((parents < 0)[:, None, None], np.eye(3), k[np.maximum(parents, 0)])  # (J, 3, 3)
    left = np.swapaxes(k_parent, -1, -2) @ m  # K_p^T M
    right = m @ k  # M K_j
    local = matrix_from_quat(motion.rotations)  # (F, J, 3, 3)
    new_r = left[None] @ local @ right[None]
    new_t = np.einsum("jab,fjb->fja", left, motion.translations)
    # new values of joint j belong to joint s(j); s is an involution so indexing by s places them
    rotations = quat_from_matrix(new_r[:, perm])
    translations = new_t[:, perm]
    for j in range(sk.num_joints):
        if not sk.has_position(j):
            translations[:, j] = sk.offsets[j]
    return Motion(sk, rotations, translations, motion.fps, motion.scale, motion.source)
