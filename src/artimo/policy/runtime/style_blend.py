"""Style mixing by blending time-warped pure-style rollouts (``ControllerConfig.style_mixing="rollouts"``).

A mix of styles ``{a: w_a, b: w_b, ...}`` runs one rollout per style of the mix, each the controller in
that style alone (its own state, its own speed), forked from the controller's state when the mix
begins. The rollouts are registered in time by their phases (motion blending's time warping, Kovar
and Gleicher 2003, with the controller's own phase variables as the registration): each output frame
the blend's phase advances by the weighted mean ``f = sum_i w_i f_i`` of the rollouts' phase rates
``f_i`` (cycles per frame, a running mean of their phase advance), and rollout ``i`` is advanced by
``(f + k e_i) / f_i`` of its frames (a fraction: its poses are interpolated between its frames; it
steps as often as needed), where ``e_i`` is its phase lag behind the blend's phase, corrected at
``k`` per frame, so the rollouts stay in phase. The pose is then the weighted blend of the rollouts'
root-relative poses (positions and velocities linearly, rotations by the polar factor of the
weighted sum of matrices, then bones aimed and rebuilt by forward kinematics as the controller's
read does), placed on a root that advances by the weighted blend of the rollouts' root motion in
their own root frames.

Why (docs/tuning.md, "Style mixing"): the shipped model's styles depend on speed (its elderly at
1.15 m/s steps at 158 steps/min and leans 4.7 deg, where pure elderly walks 0.78 m/s at 126 and
10.8 deg), so any mix that shares one state, walking at the mix's speed, steps faster than both
parents. Blending rollouts that each keep their own speed and gait makes stride the weighted mean of
the parents' and cadence the weighted mean of their rates.

When the mix ends (a pure style, or another set of styles) the controller continues from the blended
pose, with the trajectory, action, contact and phase history of the rollout of the new style (else
the heaviest), moved rigidly onto the blend's root.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

from artimo.control.command import Control

#: the :class:`~artimo.policy.runtime.controller.Controller` a blend belongs to (typed loosely: the
#: controller imports this module, not the other way round)
Controller = Any

__all__ = ["PHASE_GAIN", "RATE_SMOOTHING", "StyleBlend"]

#: share of the phase lag behind the blend corrected per frame
PHASE_GAIN = 0.1
#: weight of the newest phase advance in each rollout's running phase rate
RATE_SMOOTHING = 0.1
#: the time-warp rate of a rollout is kept within these (frames of the rollout per output frame)
RATE_LIMITS = (0.5, 2.0)

_STATE = ("h_pos", "h_yaw", "h_vel", "h_act", "h_con", "h_phi", "h_amp", "f_pos", "f_dir", "f_vel", "f_act",
          "phi", "amp", "standing")


def _rot_y(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _wrap(cycles: np.ndarray) -> np.ndarray:
    """Phase differences (cycles) into [-0.5, 0.5)."""
    return np.mod(cycles + 0.5, 1.0) - 0.5


def _polar(m: np.ndarray) -> np.ndarray:
    """The nearest rotations ``(..., 3, 3)`` to matrices ``m`` (polar factor, by SVD)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))[..., None]
    u = u.copy()
    u[..., :, -1] *= d
    return u @ vt


@dataclasses.dataclass
class _Frame:
    """One frame of a rollout in its root frame: rotations ``(Js, 3, 3)``, positions, velocities ``(Js, 3)``,
    contacts ``(C,)``, phases ``(C,)`` (cycles), and its root ``(3,)`` and unwrapped yaw (world)."""

    rot: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    contacts: np.ndarray
    phi: np.ndarray
    root: np.ndarray
    yaw: float


class _Rollout:
    """One style's rollout: its own controller, a buffer of its frames, its clock and phase rate."""

    def __init__(self, owner: Controller, style: int) -> None:
        c = copy.copy(owner)
        for k, v in vars(owner).items():
            if isinstance(v, np.ndarray):
                setattr(c, k, v.copy())
        c._rng = copy.deepcopy(owner._rng)  # noqa: SLF001 (a fork of the same class)
        c._blend = None  # noqa: SLF001
        c.config = dataclasses.replace(owner.config, style_mixing="labels")
        self.ctl, self.style, self.name = c, style, owner.styles[style]
        self.frames = [self._frame(float(c.yaw))]
        self.start = 0  # index (in the rollout's frames) of self.frames[0]
        self.tau = 0.0  # the rollout's clock (its frames) at the current output frame
        self.rate: float | None = None  # running phase advance (cycles per frame of the rollout)

    def _frame(self, yaw: float) -> _Frame:
        c = self.ctl
        r = _rot_y(yaw)
        return _Frame(r.T @ c.rot, (c.pos - c.root) @ r, c.vel @ r, c.contacts.copy(), c.phi[0].copy(),
                      c.root.copy(), yaw)

    def advance_to(self, tau: float, control: Control) -> None:
        """Step the rollout until its frames reach ``ceil(tau)``."""
        while self.start + len(self.frames) - 1 < np.ceil(tau - 1e-9):
            c = self.ctl
            before, yaw0 = c.phi[0].copy(), self.frames[-1].yaw
            c.step(dataclasses.replace(control, styles={self.name: 1.0}))
            adv = float(np.mean(_wrap(c.phi[0] - before)))
            self.rate = adv if self.rate is None else (1 - RATE_SMOOTHING) * self.rate + RATE_SMOOTHING * adv
            self.frames.append(self._frame(yaw0 + float(np.remainder(c.yaw - yaw0 + np.pi, 2 * np.pi) - np.pi)))

    def at(self, tau: float) -> tuple[_Frame, _Frame, float]:
        """The frames around clock ``tau`` and the interpolation weight of the later one."""
        i = int(np.floor(tau + 1e-9)) - self.start
        a = float(tau - (i + self.start))
        f0 = self.frames[i]
        f1 = self.frames[min(i + 1, len(self.frames) - 1)]
        return f0, f1, a

    def trim(self) -> None:
        """Drop the frames before the current clock's."""
        drop = int(np.floor(self.tau + 1e-9)) - self.start
        if drop > 0:
            del self.frames[:drop]
            self.start += drop


class StyleBlend:
    """The rollouts of a mix of ``styles`` (indices into the controller's styles), forked from ``owner``'s
    state; :meth:`step` writes the blended pose into ``owner``."""

    def __init__(self, owner: Controller, styles: tuple[int, ...]) -> None:
        self.owner, self.styles = owner, styles
        self.rollouts = [_Rollout(owner, s) for s in styles]
        self.weights = np.full(len(styles), 1.0 / len(styles))  # the last step's, normalized
        body, pr = owner.body, owner.character.profile
        names = list(owner.layout.joints)
        feet = pr.contact_joints
        ends = [pr.left_hand, pr.right_hand, feet[0], feet[2] if len(feet) > 2 else feet[1]]
        self.limbs: list[tuple[int, int, int, float, float]] = []  # (root, middle, end, lengths) of two-bone limbs
        for name in ends:
            c = names.index(name)
            b = int(body.parent[c])
            a = int(body.parent[b]) if b >= 0 else -1
            if a >= 0:
                self.limbs.append((a, b, c, float(np.linalg.norm(body.bone[b])), float(np.linalg.norm(body.bone[c]))))

    def _limbs(self, pos: np.ndarray) -> np.ndarray:
        """``pos (Js, 3)`` with the hands and ankles kept where the blend puts them and their elbows and knees
        moved (two-bone inverse kinematics, in the plane of the blended joint) so both bones keep their
        lengths; an end out of reach is pulled in along the limb."""
        out = pos.copy()
        for a, b, c, l1, l2 in self.limbs:
            ac = pos[c] - pos[a]
            dist = float(np.linalg.norm(ac))
            if dist < 1e-9:
                continue
            u = ac / dist
            d = float(np.clip(dist, abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6))
            along = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
            h = float(np.sqrt(max(l1 * l1 - along * along, 0.0)))
            pole = pos[b] - pos[a]
            pole = pole - (pole @ u) * u
            n = float(np.linalg.norm(pole))
            if n < 1e-9:
                continue
            out[b] = pos[a] + along * u + h * pole / n
            out[c] = pos[a] + d * u
        return out

    @staticmethod
    def _sample(r: _Rollout) -> tuple[np.ndarray, float, np.ndarray]:
        """Rollout ``r`` at its clock: root ``(3,)``, unwrapped yaw (rad), phases ``(C,)`` (cycles)."""
        f0, f1, a = r.at(r.tau)
        root = (1 - a) * f0.root + a * f1.root
        yaw = (1 - a) * f0.yaw + a * f1.yaw
        phi = np.mod(f0.phi + a * _wrap(f1.phi - f0.phi), 1.0)
        return root, yaw, phi

    def step(self, control: Control, weights: np.ndarray) -> None:
        """One output frame of the mix with style weights ``weights (S,)`` (those of :attr:`styles` used,
        normalized to sum 1)."""
        o = self.owner
        w = np.array([weights[s] for s in self.styles], dtype=np.float64)
        w = w / w.sum()
        self.weights = w
        for r in self.rollouts:
            r.advance_to(r.tau + 1.0, control)  # at least one frame ahead, so every rate is known
        before = [self._sample(r) for r in self.rollouts]
        rates = np.array([r.rate or 0.0 for r in self.rollouts])
        f = float(w @ rates)
        phis = np.stack([b[2] for b in before])  # (N, C) cycles
        ang = 2 * np.pi * phis
        target = np.arctan2(w @ np.sin(ang), w @ np.cos(ang)) / (2 * np.pi)  # (C,) the blend's phase
        for i, r in enumerate(self.rollouts):
            lag = float(np.mean(_wrap(target - phis[i])))
            step = (f + PHASE_GAIN * lag) / rates[i] if rates[i] > 1e-3 else 1.0
            r.tau += float(np.clip(step, *RATE_LIMITS))
            r.advance_to(r.tau, control)
        # the root: each rollout's motion over its clock step, in its own root frame, blended
        move, turn = np.zeros(3), 0.0
        for wi, r, (root0, yaw0, _) in zip(w, self.rollouts, before, strict=True):
            root1, yaw1, _ = self._sample(r)
            move += wi * (_rot_y(yaw0).T @ (root1 - root0))
            turn += wi * (yaw1 - yaw0)
        root = o.root + _rot_y(o.yaw) @ move
        root[1] = o.root[1]
        yaw = float(np.remainder(o.yaw + turn + np.pi, 2 * np.pi) - np.pi)
        # the pose: root-relative, blended over the rollouts and their two frames around the clock
        rot = np.zeros_like(o.rot)
        pos, vel, con = np.zeros_like(o.pos), np.zeros_like(o.vel), np.zeros_like(o.contacts)
        for wi, r in zip(w, self.rollouts, strict=True):
            f0, f1, a = r.at(r.tau)
            for fr, wf in ((f0, wi * (1 - a)), (f1, wi * a)):
                rot += wf * fr.rot
                pos += wf * fr.pos
                vel += wf * fr.vel
                con += wf * fr.contacts
            r.trim()
        ry = _rot_y(yaw)
        rot, pos = ry @ _polar(rot), pos @ ry.T + root
        pos = self._limbs(pos)
        rot = o.body.align(rot, pos)
        o.rot, o.pos, o.vel = rot, o.body.fk(rot, pos[0]), vel @ ry.T
        o.root, o.yaw, o.contacts = root, yaw, con
        o.frame += 1

    def adopt(self, prefer: tuple[int, ...]) -> None:
        """End the mix: ``owner`` keeps the blended pose and takes the trajectory, action, contact and phase
        history of the rollout of the first style of ``prefer`` (indices) that has one (else the mix's
        heaviest style, by its last weights), moved rigidly from that rollout's root onto the owner's."""
        o = self.owner
        order = [*prefer, *(self.styles[i] for i in np.argsort(-self.weights, kind="stable"))]
        pick = next(r for s in order for r in self.rollouts if r.style == s)
        c = pick.ctl
        turn = float(o.yaw - c.yaw)
        ry = _rot_y(turn)
        for name in _STATE:
            v = getattr(c, name)
            setattr(o, name, v.copy() if isinstance(v, np.ndarray) else v)
        o.h_pos = (c.h_pos - c.root) @ ry.T + o.root
        o.f_pos = (c.f_pos - c.root) @ ry.T + o.root
        o.h_yaw = c.h_yaw + turn
        o.h_vel, o.f_vel, o.f_dir = c.h_vel @ ry.T, c.f_vel @ ry.T, c.f_dir @ ry.T
