"""PD gains of the skeleton humanoid, by the role of each joint and scaled by the body.

Table values are for a 70 kg, 1.7 m body (DeepMimic-like gains, ``docs/references.md#pd-gains``): hips
and knees 500 N m/rad, ankles 400, spine 1000, toes 50. Arm and neck joints get ``limb_factor`` times
the static gravity torque of what they carry per radian (``m_subtree g l``), clipped to
``[kp_min, kp_limb_max]``. Everything scales with mass x height (torque per radian ~ m g l).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from artimo.sim.constants import REFERENCE_HEIGHT, REFERENCE_MASS

__all__ = ["GainConfig", "LegChain", "actuator_damping", "hinge_inertia", "joint_gains", "leg_chains"]


@dataclass(frozen=True)
class GainConfig:
    """PD gains (N m/rad for 70 kg, 1.7 m) and actuator limits.

    Attributes:
        kp_leg: hips and knees.
        kp_ankle: the first foot joint of each leg.
        kp_toe: foot joints after the ankle.
        kp_spine: upper-body joints that carry a branch (spine, chest).
        limb_factor: arm/neck kp = factor x subtree mass x g x lever (s^-0 multiple of gravity torque).
        kp_min: lowest gain.
        kp_limb_max: highest arm/neck gain.
        kv_ratio: kv = kv_ratio x kp (s).
        force_limit_ratio: actuator force limit = ratio x kp (N m).
        scale: a global factor on every gain.
    """

    kp_leg: float = 500.0
    kp_ankle: float = 400.0
    kp_toe: float = 50.0
    kp_spine: float = 1000.0
    limb_factor: float = 40.0
    kp_min: float = 50.0
    kp_limb_max: float = 400.0
    kv_ratio: float = 0.1
    force_limit_ratio: float = 0.6
    scale: float = 1.0


@dataclass(frozen=True)
class LegChain:
    """One leg: ``joints`` from the first joint below the root to the last foot joint; ``feet`` the foot
    joints (ankle, toe) at its end; ``hip`` the position in ``joints`` of the hip joint, the thigh's
    (after a zero-length pelvis joint such as CMU's ``LHipJoint``, whose bone runs to the hip)."""

    joints: tuple[int, ...]
    feet: tuple[int, ...]
    hip: int = 0

    def length(self, offsets: np.ndarray) -> float:
        """Hip-to-ankle length, m (sum of the bone offsets from the hip joint down to the first foot joint)."""
        k = self.joints.index(self.feet[0])
        return float(sum(np.linalg.norm(offsets[j]) for j in self.joints[self.hip + 1 : k + 1]))


def _path_below(parents: Sequence[int], root: int, j: int) -> list[int] | None:
    path = [j]
    while parents[path[-1]] != root:
        if parents[path[-1]] < 0:
            return None
        path.append(parents[path[-1]])
    return path[::-1]


def leg_chains(
    parents: Sequence[int], root: int, positions: np.ndarray, feet: Sequence[int | str] | None = None,
    hips: Sequence[int] = (),
) -> list[LegChain] | str:
    """The two legs below ``root``, or a message saying why none were found.

    Args:
        parents: parent index per joint.
        root: the free-joint joint.
        positions: (J, 3) y-up global positions of a standing pose (to find the lowest leaves).
        feet: foot joint indices (ankle and toe per leg); default: the last two joints of the two
            lowest leaf chains in different branches.
        hips: the hip joints (a profile's), where they are not the first joints below the root.
    """
    J = len(parents)
    if feet is not None:
        bad = [f for f in feet if not isinstance(f, (int, np.integer))]
        if bad:
            return f"foot joints {bad} are not in the skeleton"
        groups: dict[int, list[int]] = {}
        foot_paths: dict[int, list[int]] = {}
        for f in feet:
            path = _path_below(parents, root, int(f))
            if path is None:
                return f"foot joint {f} is not below the root joint {root}"
            groups.setdefault(path[0], []).append(int(f))
            foot_paths[int(f)] = path
        if len(groups) != 2:
            return f"expected feet on two legs below the root, found {len(groups)} branches"
        chains = []
        for fs in groups.values():
            fs = sorted(fs)
            path = foot_paths[fs[-1]]
            hip = next((k for k, j in enumerate(path) if j in hips), 0)
            chains.append(LegChain(tuple(path), tuple(j for j in path if j in fs), hip))
        return chains
    leaves = [j for j in range(J) if j != root and not any(p == j for p in parents)]
    below = {j: p for j in leaves if (p := _path_below(parents, root, j)) is not None}
    leaves = sorted(below, key=lambda j: positions[j][1])
    chosen: list[list[int]] = []
    for leaf in leaves:
        path = below[leaf]
        if len(path) >= 2 and all(path[0] != c[0] for c in chosen) and positions[leaf][1] < positions[root][1]:
            chosen.append(path)
        if len(chosen) == 2:
            break
    if len(chosen) != 2:
        return "could not find two legs (leaf chains of two or more joints ending below the root)"
    return [LegChain(tuple(p), tuple(p[-2:]) if len(p) >= 3 else (p[-1],)) for p in chosen]


def joint_gains(
    model: mujoco.MjModel,
    skeleton,
    body_ids: np.ndarray,
    chains: Sequence[LegChain],
    root: int,
    actuated: Sequence[str],
    config: GainConfig,
    *,
    mass: float,
    height: float,
) -> np.ndarray:
    """kp per actuator (N m/rad), in the order of ``actuated`` (hinge names ``<joint>_<axis>``)."""
    names = list(skeleton.names)
    parents = list(skeleton.parents)
    scale = config.scale * (mass / REFERENCE_MASS) * (height / REFERENCE_HEIGHT)
    leg_role: dict[int, float] = {}
    for ch in chains:
        for j in ch.joints:
            if j not in ch.feet:
                leg_role[j] = config.kp_leg
        for k, f in enumerate(ch.feet):
            leg_role[f] = config.kp_ankle if k == 0 else config.kp_toe
    n_kids = [sum(1 for p in parents if p == j) for j in range(len(names))]

    def leaves_below(j: int) -> int:
        kids = [c for c, p in enumerate(parents) if p == j]
        return 1 if not kids else sum(leaves_below(c) for c in kids)

    per_joint: dict[str, float] = {}
    for j, name in enumerate(names):
        if body_ids[j] < 0 or j == root:
            continue
        if j in leg_role:
            kp = leg_role[j] * scale
        elif leaves_below(j) > 1 or n_kids[j] > 1:
            kp = config.kp_spine * scale
        else:
            b = body_ids[j]
            m_sub = float(model.body_subtreemass[b])
            lever = _straight_lever(model, b)
            g = float(np.linalg.norm(model.opt.gravity))
            kp = float(np.clip(config.limb_factor * m_sub * g * lever, config.kp_min * scale,
                               config.kp_limb_max * scale))
        per_joint[name] = kp
    out = np.empty(len(actuated))
    for i, h in enumerate(actuated):
        out[i] = per_joint[h.rsplit("_", 1)[0]]
    return out


def _straight_lever(model: mujoco.MjModel, body: int) -> float:
    """Distance (m) from ``body``'s origin to its subtree's centre of mass with the chain straight:
    the mass-weighted path length to each body's centre of mass (a pose-independent lever)."""
    num, den = 0.0, 0.0
    path = {body: 0.0}
    for b in range(body, model.nbody):
        if b != body:
            p = int(model.body_parentid[b])
            if p not in path:
                continue
            path[b] = path[p] + float(np.linalg.norm(model.body_pos[b]))
        m = float(model.body_mass[b])
        num += m * (path[b] + float(np.linalg.norm(model.body_ipos[b])))
        den += m
    return num / den if den > 0 else 0.0


def hinge_inertia(model: mujoco.MjModel) -> np.ndarray:
    """(nv,) diagonal of the joint-space mass matrix at the model's rest pose (``qpos0``), armature
    included: kg m^2 for hinges (kg for a free joint's translations)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return np.diag(full).copy()


def actuator_damping(model: mujoco.MjModel, kp: np.ndarray, dofs: np.ndarray, kv_ratio: float,
                     damping_ratio_cap: float | None = None) -> np.ndarray:
    """Actuator damping kv (nu,), N m s/rad: ``kv_ratio x kp``, at most ``damping_ratio_cap`` times
    critical damping ``2 sqrt(kp I)`` (``I`` the hinge's inertia at rest, :func:`hinge_inertia`;
    ``dofs`` (nu,) the dof of each actuator).

    MuJoCo integrates actuator damping implicitly, after the constraint solver: the step uses
    ``(M + h kv)^-1`` where the contact forces were solved with ``M^-1``. On a light hinge (a shin's
    twist, a foot: ``I`` about 0.02 kg m^2 against ``h kv`` about 0.05 at 480 Hz) the two differ by a
    factor of three. Capping kv at critical damping bounds ``h kv / I`` there; with the leg armature
    it slowed the slide of planted, loaded soles (``docs/tuning.md#damping-cap-and-leg-armature``).
    """
    kv = kv_ratio * np.asarray(kp, dtype=float)
    if damping_ratio_cap is None:
        return kv
    return np.minimum(kv, 2.0 * damping_ratio_cap * np.sqrt(kp * hinge_inertia(model)[dofs]))
