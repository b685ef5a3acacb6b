"""What the paper's per-sample metrics miss, measured on long rollouts of joint positions.

The paper scores single predictions (about 0.5 s of data each). A controller feeds its own
predictions back for minutes, where other failures show: feet that slide while in contact, jitter,
bones that stretch, motion that freezes or explodes, seeds that all produce the same motion. Every
function here takes world joint positions ``(F, J, 3)`` in metres (Y up) at ``fps`` frames/s, from a
rollout or from real data (the reference values a model should reach).
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from artimo.errors import ArtimoError
from artimo.policy.data.layout import Layout

__all__ = [
    "CollapseConfig",
    "CollapseReport",
    "QualityError",
    "bone_length_error",
    "bone_lengths",
    "collapse",
    "contacts_from_height",
    "foot_skating",
    "jitter",
    "quality_summary",
    "rigid_parents",
    "seed_diversity",
    "y_sequence_to_world",
]


class QualityError(ArtimoError):
    """Rollout arrays a quality measure cannot use (wrong shape, too short, mismatched)."""


def _positions(name: str, p: np.ndarray, min_frames: int = 1) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise QualityError(f"{name}: expected joint positions of shape (F, J, 3), got {p.shape}")
    if len(p) < min_frames:
        raise QualityError(f"{name}: expected at least {min_frames} frames, got {len(p)}")
    return p


def _from_root(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Root-frame vectors ``(..., 3)`` to world (yaw about +Y; forward = (sin, 0, cos))."""
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    x, y, z = v[..., 0:1], v[..., 1:2], v[..., 2:3]
    return np.concatenate([c * x + s * z, y, -s * x + c * z], axis=-1)


def y_sequence_to_world(
    ys: np.ndarray, layout: Layout, root: np.ndarray | None = None, yaw: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate a sequence of (denormalized) outputs Y into world joint positions.

    Each ``Y_{i+1}`` holds the root update ``(dx, dyaw, dz)`` of the next root in the current root
    frame and the pose (12 per joint, position first) in the next root frame.

    Args:
        ys: ``(F, dy)`` consecutive outputs of one take or rollout.
        layout: the channel layout.
        root: ``(3,)`` start root position (m), default the origin; yaw: start yaw (rad).

    Returns:
        ``(positions (F, J, 3), roots (F, 3), yaws (F,))`` after each update.
    """
    ys = np.asarray(ys, dtype=np.float64)
    if ys.ndim != 2 or ys.shape[1] != layout.y.size:
        raise QualityError(f"Y sequence: expected shape (F, {layout.y.size}), got {ys.shape}")
    upd = ys[:, layout.y["root_update"].slice]
    yaws = yaw + np.cumsum(upd[:, 1])
    prev_yaw = np.concatenate([[yaw], yaws[:-1]])
    step = np.stack([upd[:, 0], np.zeros(len(ys)), upd[:, 2]], axis=1)
    start = np.zeros(3) if root is None else np.asarray(root, dtype=np.float64)
    roots = start + np.cumsum(_from_root(step, prev_yaw), axis=0)
    local = ys[:, layout.y["pose"].slice].reshape(len(ys), -1, 12)[:, :, :3]
    world = roots[:, None, :] + _from_root(local, yaws[:, None])
    return world, roots, yaws


def contacts_from_height(
    positions: np.ndarray, joints: list[int], fps: float, height: float = 0.05, speed: float = 0.5
) -> np.ndarray:
    """Contact states ``(F, len(joints))``: joint below ``height`` m and slower than ``speed`` m/s."""
    p = _positions("positions", positions, 2)[:, joints]
    v = np.zeros(p.shape[:2])
    v[1:] = np.linalg.norm(np.diff(p, axis=0), axis=-1) * fps
    v[0] = v[1]
    floor = np.percentile(p[..., 1], 5)  # the floor height, robust to offsets
    return (p[..., 1] - floor < height) & (v < speed)


def foot_skating(positions: np.ndarray, contacts: np.ndarray, joints: list[int]) -> float:
    """Mean horizontal slide of contact joints while in contact, in mm per frame (a diagnostic: the clip's
    foot skating, as ``artimo record`` and ``artimo generate`` report it, is the height-weighted
    :func:`artimo.motion.foot_skating.motion_foot_skating`).

    Args:
        positions: ``(F, J, 3)`` world positions (m).
        contacts: ``(F, len(joints))`` contact states (bool, or values thresholded at 0.5).
        joints: indices of the contact joints in ``positions``.

    Returns:
        the mean over (frame pair, joint) with contact at both frames of the horizontal (XZ)
        displacement, mm/frame; 0 if there is no such pair.
    """
    p = _positions("positions", positions, 2)[:, joints]
    c = np.asarray(contacts) > 0.5
    if c.shape != p.shape[:2]:
        raise QualityError(f"contacts: expected shape {p.shape[:2]}, got {c.shape}")
    both = c[1:] & c[:-1]
    if not both.any():
        return 0.0
    d = np.diff(p, axis=0)[..., [0, 2]]
    return float(np.linalg.norm(d, axis=-1)[both].mean() * 1000.0)


def jitter(positions: np.ndarray, fps: float) -> dict[str, float]:
    """Mean joint acceleration (m/s²) and jerk (m/s³) magnitudes, from finite differences."""
    p = _positions("positions", positions, 4)
    acc = np.diff(p, 2, axis=0) * fps**2
    jerk = np.diff(p, 3, axis=0) * fps**3
    return {
        "acceleration": float(np.linalg.norm(acc, axis=-1).mean()),
        "jerk": float(np.linalg.norm(jerk, axis=-1).mean()),
    }


def bone_lengths(positions: np.ndarray, parents: tuple[int, ...]) -> np.ndarray:
    """Lengths ``(F, B)`` (m) of the bones ``j -> parents[j]`` for every joint with a parent."""
    p = _positions("positions", positions)
    if len(parents) != p.shape[1]:
        raise QualityError(f"parents: expected {p.shape[1]} entries, got {len(parents)}")
    kids = [j for j, par in enumerate(parents) if par >= 0]
    return np.linalg.norm(p[:, kids] - p[:, [parents[j] for j in kids]], axis=-1)


def rigid_parents(positions: np.ndarray, root: int = 0) -> tuple[int, ...]:
    """A bone tree inferred from real motion: the spanning tree of the steadiest joint distances.

    Edge weight between two joints = the standard deviation of their distance over the frames
    (plus a tiny multiple of the mean distance, to break ties toward near joints). On motion capture
    with fixed bone offsets the bones have zero spread, so the minimum spanning tree is the
    skeleton. Returns the tree's ``parents`` seen from ``root`` (usable by :func:`bone_lengths`).
    """
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

    p = _positions("positions", positions, 2)
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)  # (F, J, J)
    score = d.std(0) + 1e-6 * d.mean(0) + 1e-12
    np.fill_diagonal(score, 0.0)
    tree = minimum_spanning_tree(score)
    _, pred = breadth_first_order(tree, root, directed=False)
    parents = [int(v) if v >= 0 else -1 for v in pred]
    parents[root] = -1
    return tuple(parents)


def bone_length_error(
    positions: np.ndarray, parents: tuple[int, ...], reference: np.ndarray | None = None
) -> dict[str, float]:
    """Bone-length error against ``reference (B,)`` lengths (default: the first frame's), in mm.

    Returns:
        ``mean_mm`` (mean absolute error), ``max_mm``, and ``mean_rel`` (relative to the length).
    """
    lengths = bone_lengths(positions, parents)
    ref = lengths[0] if reference is None else np.asarray(reference, dtype=np.float64)
    if ref.shape != lengths.shape[1:]:
        raise QualityError(f"reference bone lengths: expected shape {lengths.shape[1:]}, got {ref.shape}")
    err = np.abs(lengths - ref)
    return {
        "mean_mm": float(err.mean() * 1000),
        "max_mm": float(err.max() * 1000),
        "mean_rel": float((err / np.maximum(ref, 1e-6)).mean()),
    }


@dataclasses.dataclass(frozen=True)
class CollapseConfig:
    """Thresholds of :func:`collapse`.

    Attributes:
        window_s: length of the windows the rollout is cut into (s).
        freeze_speed: a window whose mean root-relative joint speed is below this (m/s) is frozen.
        explode_extent: a frame with a joint farther than this from the root (m) has exploded.
        chaos_jerk: a rollout whose mean joint jerk exceeds this (m/s³) is ``chaotic``: a body
            that stays whole and moves but shakes from frame to frame, which the extent and speed
            tests cannot see (the controller rebuilds every pose from the skeleton's bones). The
            Bandai capture has a mean joint jerk of about 120 m/s³, the shipped transformer's
            rollouts about 110; undertrained GANs 1,900-330,000 (docs/results). 1,000 is about 8x
            the capture.
    """

    window_s: float = 2.0
    freeze_speed: float = 0.05
    explode_extent: float = 3.0
    chaos_jerk: float = 1000.0


@dataclasses.dataclass(frozen=True)
class CollapseReport:
    """Drift and collapse of a rollout.

    Attributes:
        verdict: ``"ok"``, ``"freeze"`` (some window frozen), ``"explode"`` (non-finite or too
            big) or ``"chaotic"`` (mean joint jerk above ``chaos_jerk``), the first that applies in
            the order explode, freeze, chaotic.
        jerk: mean joint jerk magnitude of the finite frames (m/s³; NaN below 4 frames).
        frozen_fraction: fraction of windows that are frozen.
        first_bad_frame: first exploded frame, else -1.
        pose_speed: ``(W,)`` mean root-relative joint speed per window (m/s).
        extent: ``(W,)`` mean distance of the joints from the root joint per window (m).
        extent_drift: last window's extent over the first's, minus 1.
        height_drift: last window's mean root-joint height minus the first's (m).
    """

    verdict: str
    frozen_fraction: float
    first_bad_frame: int
    pose_speed: np.ndarray
    extent: np.ndarray
    extent_drift: float
    height_drift: float
    jerk: float = float("nan")


def collapse(
    positions: np.ndarray, fps: float, root: int = 0, cfg: CollapseConfig = CollapseConfig()
) -> CollapseReport:
    """Detect freezing, explosion and slow drift of the pose in a long rollout."""
    p = np.asarray(positions, dtype=np.float64)
    _positions("positions", np.nan_to_num(p), 2)
    rel = p - p[:, root : root + 1]
    dist = np.linalg.norm(rel, axis=-1)
    bad = ~np.isfinite(dist).all(1) | (np.nan_to_num(dist, nan=np.inf).max(1) > cfg.explode_extent)
    first_bad = int(np.argmax(bad)) if bad.any() else -1
    good = p[: first_bad] if first_bad >= 0 else p
    w = max(2, round(cfg.window_s * fps))
    n_win = len(good) // w
    speeds, extents, heights = [], [], []
    for i in range(n_win):
        seg = good[i * w : (i + 1) * w]
        r = seg - seg[:, root : root + 1]
        speeds.append(float(np.linalg.norm(np.diff(r, axis=0), axis=-1).mean() * fps))
        extents.append(float(np.linalg.norm(r, axis=-1).mean()))
        heights.append(float(seg[:, root, 1].mean()))
    speeds_a, extents_a = np.array(speeds), np.array(extents)
    frozen = float((speeds_a < cfg.freeze_speed).mean()) if n_win else 0.0
    jerk = float(np.linalg.norm(np.diff(good, 3, axis=0), axis=-1).mean() * fps**3) if len(good) >= 4 else float("nan")
    if first_bad >= 0:
        verdict = "explode"
    elif frozen > 0:
        verdict = "freeze"
    else:
        verdict = "chaotic" if jerk > cfg.chaos_jerk else "ok"
    drift = float(extents_a[-1] / max(extents_a[0], 1e-9) - 1.0) if n_win else float("nan")
    hdrift = float(heights[-1] - heights[0]) if n_win else float("nan")
    return CollapseReport(verdict, frozen, first_bad, speeds_a, extents_a, drift, hdrift, jerk)


def seed_diversity(rollouts: np.ndarray, root: int = 0, skip_s: float = 1.0, fps: float = 30.0) -> dict[str, float]:
    """Diversity of rollouts of the same control from different seeds.

    Args:
        rollouts: ``(S, F, J, 3)`` world positions of S >= 2 seeds.
        root: the root joint; poses are compared root-relative, trajectories by the root.
        skip_s: seconds skipped at the start (all seeds start from the same state).

    Returns:
        ``pose_m``: mean over seed pairs, frames and joints of the distance between root-relative
        joint positions (m); ``root_m``: mean over seed pairs and frames of the root distance (m).
    """
    r = np.asarray(rollouts, dtype=np.float64)
    if r.ndim != 4 or r.shape[0] < 2 or r.shape[3] != 3:
        raise QualityError(f"rollouts: expected shape (S >= 2, F, J, 3), got {r.shape}")
    r = r[:, round(skip_s * fps) :]
    if r.shape[1] == 0:
        raise QualityError(f"rollouts: nothing left after skipping {skip_s} s")
    rel = r - r[:, :, root : root + 1]
    pose, traj = [], []
    for a, b in itertools.combinations(range(len(r)), 2):
        pose.append(np.linalg.norm(rel[a] - rel[b], axis=-1).mean())
        traj.append(np.linalg.norm(r[a, :, root] - r[b, :, root], axis=-1).mean())
    return {"pose_m": float(np.mean(pose)), "root_m": float(np.mean(traj))}


def quality_summary(
    positions: np.ndarray,
    parents: tuple[int, ...],
    contact_joints: list[int],
    fps: float,
    contacts: np.ndarray | None = None,
    reference_lengths: np.ndarray | None = None,
    root: int = 0,
) -> dict[str, float | str]:
    """Every single-rollout measure at once (contacts from heights if not given), JSON-ready."""
    p = _positions("positions", positions, 4)
    c = contacts_from_height(p, contact_joints, fps) if contacts is None else contacts
    col = collapse(p, fps, root)
    finite = p[: col.first_bad_frame] if col.first_bad_frame >= 0 else p
    out: dict[str, float | str] = {"verdict": col.verdict, "frozen_fraction": col.frozen_fraction}
    reach = np.linalg.norm(p - p[:, root : root + 1], axis=-1)  # (F, J) m
    finite_reach = reach[np.isfinite(reach)]
    out["max_extent_m"] = float(finite_reach.max()) if finite_reach.size else float("inf")
    out["first_bad_frame"] = col.first_bad_frame
    out["extent_drift"] = col.extent_drift
    out["height_drift_m"] = col.height_drift
    if len(finite) >= 4:
        out["foot_skating_mm_per_frame"] = foot_skating(finite, np.asarray(c)[: len(finite)], contact_joints)
        out["contact_fraction"] = float(np.mean(np.asarray(c)[: len(finite)] > 0.5))
        out.update({f"jitter_{k}": v for k, v in jitter(finite, fps).items()})
        out.update({f"bone_{k}": v for k, v in bone_length_error(finite, parents, reference_lengths).items()})
    return out
