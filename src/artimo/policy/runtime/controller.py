"""The run-time controller: each frame, control -> feed -> predict -> read (LMP's control loop).

Per frame (LMP, Starke et al. 2020, ``NeuralAnimation.cs``; ``docs/references.md#control-loop``):

1. **Control.** The root series of the next frame is sampled from the history (past keys) and from
   the predicted future keys (linear interpolation one frame ahead). The user's command is written
   into the future keys with blend curves over ``r(k) = (k - pivot) / (last - pivot)``:
   ``ActivateCurve(r, bias, start, end) = start + (end - start) (1 - (1 - r^(1 - bias))^bias)``.
   Positions move toward ``root + velocity * t_k``, directions turn toward the facing, velocities
   and the standing/moving/speed/style action channels toward the commanded values. The commanded
   velocity itself first goes through :attr:`ControllerConfig.command_ramp` (a rate limit;
   :mod:`~artimo.policy.runtime.command_ramp`).
2. **Feed.** X is assembled from its parts with the same functions ``artimo prepare`` uses
   (:func:`~artimo.policy.data.trajectory.trajectory_features`,
   :func:`~artimo.policy.data.character_state.state_features`, :func:`~artimo.policy.data.features.assemble_x`)
   and normalized with the checkpoint's statistics, then clipped to +-5 standard deviations.
3. **Predict.** One forward pass of the generator (torch or onnxruntime). A non-finite output stops
   the rollout with :class:`~artimo.errors.ControlError`.
4. **Read.** :func:`~artimo.policy.data.features.split_y`; the root update is applied, damped by the
   commanded standing weight (an idle character does not drift), which engages over
   ``standing_engage_s`` after a stop command; the future keys become a blend of
   the controlled and the predicted keys (the network's weight falls from 1 at the pivot to 0 at
   the horizon); joint positions average the velocity-integrated previous positions with the
   predicted ones; rotations come from the predicted forward/up axes (Gram-Schmidt), and each bone
   with a single child is turned (minimal rotation) to point at its child's position; positions are
   then rebuilt by forward kinematics from the skeleton's own bone vectors, so bone lengths never
   drift (:class:`~artimo.policy.runtime.body.Body`); the pose is turned and shifted onto its root, as
   the data defines the root (hips above it, facing from hips and shoulders); contacts go through
   a smoothstep; phases advance on the unit circle by blending the predicted update and the
   predicted state, their amplitude kept above a floor.

Style mixes (two or more styles of nonzero weight) are made per ``ControllerConfig.style_mixing``:
by the weights written into the style channels above (``"labels"``, the paper's), by one batched
call with a row per style of the mix, its one-hot label on every key, whose normalized outputs are
blended and read as one (``"outputs"``, :meth:`Controller._predict`), or by blending time-warped
pure-style rollouts (``"rollouts"``, :mod:`~artimo.policy.runtime.style_blend`). A single style is
the labels path in all three.

Why the last safeguards (clipping, conforming, the amplitude floor): on a short real training run
without them the rollout left the training distribution within a frame (the Bandai takes never
stand, so ``standing`` has a std of 2e-4; the pose drifted millimetres off its root, where some
state channels vary by about a millimetre) and then exploded or froze. See ``ControllerConfig``.

The output of :meth:`Controller.step` is a :class:`Pose` (local joint rotations and translations of
the whole skeleton, root transform), which the BVH writer and the retargeting consume
(:meth:`Rollout.motion`).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Iterable

import numpy as np

from artimo.control.command import Control, ResolvedControl, resolve_control
from artimo.errors import ControlError
from artimo.policy.data.actions import moving_weight
from artimo.policy.data.character_state import state_features, state_to_world
from artimo.policy.data.features import XParts, assemble_x, split_y
from artimo.policy.data.layout import Layout
from artimo.policy.data.normalization import Normalization
from artimo.policy.data.phases import phase_vectors
from artimo.policy.data.root import facing_directions, vectors_from_root_frame, wrap_angle, yaw_from_direction
from artimo.policy.data.timeseries import TimeSeriesConfig, key_offsets
from artimo.policy.data.trajectory import apply_root_update, trajectory_features
from artimo.policy.runtime.body import Body
from artimo.policy.runtime.character import Character
from artimo.policy.runtime.command_ramp import ramp_velocity
from artimo.policy.runtime.controller_config import BlendCurve, ControllerConfig, activate_curve
from artimo.policy.runtime.pose import Pose, Rollout
from artimo.policy.runtime.style_blend import StyleBlend
from artimo.policy.runtime.style_speeds import with_style_speeds

__all__ = [
    "BlendCurve",
    "Controller",
    "ControllerConfig",
    "Pose",
    "Rollout",
    "activate_curve",
    "with_style_speeds",
]

log = logging.getLogger(__name__)

#: A network maps one normalized condition ``(dx,)`` float32 to one normalized output ``(dy,)``.
Network = Callable[[np.ndarray], np.ndarray]


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray | float) -> np.ndarray:
    return a + (b - a) * w


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


class Controller:
    """Drives a trained generator frame by frame from :class:`~artimo.control.command.Control` values.

    Args:
        network: normalized ``x (dx,)`` float32 -> normalized ``y (dy,)`` (:class:`TorchNetwork`
            or :class:`~artimo.policy.runtime.onnx_export.OnnxNetwork`).
        layout, norm: the checkpoint's layout and normalization.
        character: the skeleton the model was trained on, with a starting pose.
        config: the loop's settings.
    """

    def __init__(self, network: Network, layout: Layout, norm: Normalization, character: Character,
                 config: ControllerConfig = ControllerConfig()) -> None:
        character.check_layout(layout)
        config = with_style_speeds(config, layout)
        self.network, self.layout, self.norm, self.character, self.config = network, layout, norm, character, config
        lay = layout
        self.fps = lay.fps
        k, p = lay.keys, lay.pivot
        if p < 1 or k - p - 1 < 1:
            raise ControlError(f"controller: needs past and future keys, layout has keys={k}, pivot={p}")
        self.off = key_offsets(TimeSeriesConfig(k, p, lay.span_s), lay.fps)
        self.hist_len = int(1 - self.off[0])
        # the future samples one frame ahead: queries off[k] + 1 (k >= P), linear between the nodes
        # [0, off[P+1:]]; past the last node the value is held (positions move on with the velocity)
        nodes = np.concatenate([[0], self.off[p + 1 :]]).astype(float)
        queries = self.off[p:] + 1.0
        self.w_next = np.zeros((k - p, len(nodes)))
        for i, q in enumerate(np.minimum(queries, nodes[-1])):
            s = min(int(np.searchsorted(nodes, q, side="right")) - 1, len(nodes) - 2)
            a = (q - nodes[s]) / (nodes[s + 1] - nodes[s])
            self.w_next[i, s], self.w_next[i, s + 1] = 1.0 - a, a
        self.beyond = (np.maximum(queries - nodes[-1], 0.0) / lay.fps)[:, None]  # (K-P, 1) seconds past the last node
        self.t_next = (self.off[p:] + 1.0) / lay.fps  # (K-P,) seconds ahead of the current frame
        r = np.arange(k - p) / (k - 1 - p)
        cfg = config
        self.w_pos, self.w_dir, self.w_vel = (c(r)[:, None] for c in (cfg.position, cfg.direction, cfg.velocity))
        self.w_act, self.w_sty = cfg.actions(r)[:, None], cfg.styles(r)[:, None]
        self.w_net = 1.0 - cfg.correction(r[1:])[:, None]
        self.past_idx = self.hist_len - 1 + self.off[:p] + 1  # history rows of the past trajectory/action keys
        self.key_idx = self.hist_len - 1 + self.off[: p + 1]  # history rows of contact/phase keys of frame c
        sk = character.skeleton
        self.body = Body(character)
        self.joints = self.body.joints
        self.sensors = np.array([list(self.joints).index(sk.index(s)) for s in lay.contact_sensors])
        self.styles = lay.styles
        ab = lay.x["actions"]  # (keys, 5 + styles) flattened key-major: the style channels of every key
        self.style_cols = np.arange(ab.start, ab.start + ab.size).reshape(k, -1)[:, 5:]  # (K, S)
        if cfg.default_style is not None and cfg.default_style not in self.styles:
            raise ControlError(f"controller: default_style {cfg.default_style!r} is not one of {list(self.styles)}")
        self.default_style = cfg.default_style or ("normal" if "normal" in self.styles else self.styles[0])
        self.reset()

    # -- state -------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start from the character's pose, standing, in the default style."""
        lay, h = self.layout, self.hist_len
        pos, rot = self.body.start_pos.copy(), self.body.start_rot.copy()
        pr = self.character.profile
        names = lay.joints

        def at(name: str) -> np.ndarray:
            return pos[names.index(name)][None]

        facing = facing_directions(at(pr.left_hip), at(pr.right_hip), at(pr.left_shoulder), at(pr.right_shoulder))[0]
        self.yaw = float(yaw_from_direction(facing))
        self.root = np.array([pos[0, 0], 0.0, pos[0, 2]])
        self.pos, self.rot, self.vel = pos, rot, np.zeros_like(pos)
        a = 5 + len(self.styles)
        act = np.zeros(a)
        act[0] = 1.0
        act[3], act[4] = at(pr.left_hand)[0, 1] - pos[0, 1], at(pr.right_hand)[0, 1] - pos[0, 1]
        act[5 + self.styles.index(self.default_style)] = 1.0
        heights = pos[self.sensors, 1]
        contact = (heights - heights.min() < 0.05).astype(float)
        f = lay.keys - lay.pivot - 1
        self.h_pos, self.h_yaw = np.tile(self.root, (h, 1)), np.full(h, self.yaw)
        self.h_vel, self.h_act = np.zeros((h, 3)), np.tile(act, (h, 1))
        phi0, amp0, step = self._typical_phases()
        self.amp_floor = self.config.phase_amplitude_floor * amp0
        times = np.arange(h) - (h - 1)
        self.h_con, self.h_amp = np.tile(contact, (h, 1)), np.tile(amp0, (h, 1))
        self.h_phi = np.mod(phi0 + times[:, None] * step, 1.0)
        self.f_pos, self.f_dir = np.tile(self.root, (f, 1)), np.tile(facing, (f, 1))
        self.f_vel, self.f_act = np.zeros((f, 3)), np.tile(act, (f, 1))
        self.phi = np.mod(phi0 + self.off[lay.pivot :, None] * step, 1.0)
        self.amp = np.tile(amp0, (f + 1, 1))
        self.contacts = contact
        self.standing = 1.0  # the standing damping in effect (it engages at a limited rate)
        self.frame = 0
        self.command_velocity = np.zeros(3)  # the ramped commanded velocity of the last frame (m/s)
        self._rng = np.random.default_rng(self.config.seed)
        self._blend: StyleBlend | None = None  # the rollouts of a mix (style_mixing "rollouts")

    def _typical_phases(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Starting phases ``(C,)`` (right-side sensors half a cycle after the left), amplitudes
        ``(C,)`` and advance per frame ``(C,)``, from the checkpoint's statistics.

        The amplitude is the RMS of ``A (sin, cos)`` at the pivot, ``sqrt(mean^2 + std^2)`` summed
        over both channels; the advance is the angle of the mean phase update. A zero amplitude
        (what a standing start would suggest) lies outside data without idle takes, and an
        undertrained network then stays there: the pose freezes.
        """
        lay, norm = self.layout, self.norm
        c = len(lay.contact_sensors)
        xb, yb = lay.x["phases"], lay.y["phase_update"]
        ph = slice(xb.start + lay.pivot * c * 2, xb.start + (lay.pivot + 1) * c * 2)
        m, sd = norm.x_mean[ph].reshape(c, 2), norm.x_std[ph].reshape(c, 2)
        amp = np.sqrt((m.astype(np.float64) ** 2 + sd.astype(np.float64) ** 2).sum(-1))
        um = norm.y_mean[yb.start : yb.start + 2 * c].reshape(c, 2).astype(np.float64)
        step = np.arctan2(um[:, 0], um[:, 1]) / (2 * np.pi)
        right = {b for _, b in self.character.profile.symmetry}
        phi = np.array([0.5 if s in right else 0.0 for s in lay.contact_sensors])
        return phi, amp, step

    @property
    def profile_contact_index(self) -> np.ndarray | None:
        """Indices ``(4,)`` that reorder :attr:`Pose.contacts` (the model's sensor order) into the
        character profile's ``contact_joints`` order, or None when the sensors are not the profile's."""
        sensors = list(self.layout.contact_sensors)
        names = self.character.profile.contact_joints
        return np.array([sensors.index(n) for n in names]) if set(names) <= set(sensors) else None

    def pose(self) -> Pose:
        """The current pose (local rotations and translations of the whole skeleton)."""
        rot_l, trans = self.body.local_pose(self.rot, self.pos)
        return Pose(rot_l, trans, self.root.copy(), self.yaw, self.pos.copy(), self.contacts.copy())

    # -- one frame -------------------------------------------------------------------------------
    def _controlled_series(self, cmd) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The series of the next frame with the command written into its pivot and future keys."""
        vel = self.w_next @ np.vstack([self.h_vel[-1], self.f_vel])
        pos = self.w_next @ np.vstack([self.root, self.f_pos]) + self.beyond * self.f_vel[-1]
        dirs = _unit(self.w_next @ np.vstack([self.h_dir_now(), self.f_dir]))
        act = self.w_next @ np.vstack([self.h_act[-1], self.f_act])
        target = self.root + cmd.velocity * self.t_next[:, None]
        pos = _lerp(pos, target, self.w_pos)
        if cmd.facing is not None:
            goal = cmd.facing
        elif cmd.speed > 1e-3:
            goal = cmd.velocity / cmd.speed
        else:
            goal = None
        if goal is not None:
            cur = yaw_from_direction(dirs)
            new = cur + self.w_dir[:, 0] * wrap_angle(float(yaw_from_direction(goal)) - cur)
            dirs = np.stack([np.sin(new), np.zeros_like(new), np.cos(new)], axis=-1)
        vel = _lerp(vel, cmd.velocity, self.w_vel)
        moving = float(moving_weight(cmd.speed))
        act[:, :3] = _lerp(act[:, :3], np.array([1.0 - moving, moving, cmd.speed]), self.w_act)
        act[:, 5:] = _lerp(act[:, 5:], cmd.styles, self.w_sty)
        return pos, dirs, vel, act

    def _ramped(self, cmd: ResolvedControl) -> ResolvedControl:
        """``cmd`` with its velocity through :attr:`ControllerConfig.command_ramp` from the last frame's
        (untouched when off; :attr:`command_velocity` is updated once the frame succeeded)."""
        ramp = self.config.command_ramp
        if not ramp.active:
            return cmd
        vel = ramp_velocity(self.command_velocity, cmd.velocity, ramp, self.fps)
        return dataclasses.replace(cmd, velocity=vel, speed=float(np.linalg.norm(vel)))

    def h_dir_now(self) -> np.ndarray:
        """The current facing direction ``(3,)``."""
        return np.array([np.sin(self.yaw), 0.0, np.cos(self.yaw)])

    def step(self, control: Control) -> Pose:
        """Advance one frame under ``control``; returns the new pose.

        Raises:
            ControlError: an invalid control (:func:`~artimo.control.command.resolve_control`), a
                character state that became non-finite, or a network output of the wrong shape or
                with NaN or infinity (nothing of that frame is applied).
        """
        lay = self.layout
        if not control.styles:
            control = dataclasses.replace(control, styles={self.default_style: 1.0})
        cmd = self._ramped(resolve_control(control, self.styles, self.config.control))
        if self.config.style_mixing == "rollouts":
            on = tuple(int(i) for i in np.flatnonzero(cmd.styles > 0))
            if self._blend is not None and self._blend.styles != on:
                self._blend.adopt(on)
                self._blend = None
            if len(on) > 1:
                if self._blend is None:
                    self._blend = StyleBlend(self, on)
                self._blend.step(control, cmd.styles)
                self.command_velocity = cmd.velocity
                return self.pose()
        pos, dirs, vel, act = self._controlled_series(cmd)
        x = self._condition(pos, dirs, vel, act)
        y_n = self._predict(x, cmd.styles)
        self._read(split_y(self.norm.denormalize_y(y_n).astype(np.float64), lay), cmd, pos, dirs, vel, act)
        self.command_velocity = cmd.velocity
        return self.pose()

    def _condition(self, pos: np.ndarray, dirs: np.ndarray, vel: np.ndarray, act: np.ndarray) -> np.ndarray:
        """The raw network condition ``x (dx,)`` of the controlled series of the next frame (pivot and future
        keys) and the history.

        Raises:
            ControlError: the character state became non-finite.
        """
        lay = self.layout
        pi = self.past_idx
        traj = trajectory_features(
            np.vstack([self.h_pos[pi], pos]), np.vstack([self._dirs(pi), dirs]), np.vstack([self.h_vel[pi], vel]),
            self.root, np.asarray(self.yaw),
        )
        x = assemble_x(XParts(
            trajectory=traj,
            actions=np.vstack([self.h_act[pi], act]),
            state=state_features(self.rot, self.pos, self.vel, self.root, np.asarray(self.yaw)),
            contacts=self.h_con[self.key_idx],
            phases=phase_vectors(np.vstack([self.h_phi[self.key_idx[:-1]], self.phi]),
                                 np.vstack([self.h_amp[self.key_idx[:-1]], self.amp])),
        ), lay)
        if not np.isfinite(x).all():
            raise ControlError(f"frame {self.frame}: the character state became non-finite; the rollout is stopped")
        return x

    def _normalized(self, x: np.ndarray) -> np.ndarray:
        """The network's condition: ``x (..., dx)`` normalized and clipped (float32)."""
        x_n = self.norm.normalize_x(x)
        if self.config.input_clip > 0:
            np.clip(x_n, -self.config.input_clip, self.config.input_clip, out=x_n)
        return x_n

    def _predict(self, x: np.ndarray, styles: np.ndarray) -> np.ndarray:
        """The normalized output ``(dy,)`` for the raw condition ``x (dx,)`` under the style weights ``styles (S,)``.

        Labels mixing, or fewer than two styles of nonzero weight: one call on ``x``. Outputs mixing of
        ``B >= 2`` styles: one call on ``(B, dx)``, row ``i`` being ``x`` with style ``i``'s one-hot label
        on every key, and the rows' outputs blended with the weights (normalized to sum 1).
        """
        on = np.flatnonzero(styles > 0)
        if self.config.style_mixing != "outputs" or on.size < 2:
            return self._checked(np.asarray(self.network(self._normalized(x))), (self.layout.y.size,))
        xs = np.repeat(x[None], on.size, axis=0)  # (B, dx)
        xs[:, self.style_cols] = 0.0
        for i, s in enumerate(on):
            xs[i, self.style_cols[:, s]] = 1.0
        ys = self._checked(np.asarray(self.network(self._normalized(xs))), (on.size, self.layout.y.size))
        w = styles[on] / styles[on].sum()
        return (w @ ys.astype(np.float64)).astype(np.float32)

    def _checked(self, y_n: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """``y_n`` if it has ``shape`` and is finite, else :class:`ControlError` naming the first bad channel."""
        if y_n.shape == shape and np.isfinite(y_n).all():
            return y_n
        bad = np.flatnonzero(~np.isfinite(y_n.reshape(-1)))
        names = [c for b in self.layout.y.blocks for c in b.channels]
        what = names[bad[0] % len(names)] if bad.size and names else "?"
        raise ControlError(
            f"frame {self.frame}: the network returned {'NaN or infinity' if bad.size else f'shape {y_n.shape}'}"
            f"{f' (first in channel {what!r}, {bad.size} channels)' if bad.size else ''}; the rollout is "
            "stopped and nothing of this frame is used"
        )

    def _dirs(self, rows: np.ndarray) -> np.ndarray:
        y = self.h_yaw[rows]
        return np.stack([np.sin(y), np.zeros_like(y), np.cos(y)], axis=-1)

    def _read(self, yp, cmd, pos, dirs, vel, act) -> None:
        target = 1.0 - float(moving_weight(cmd.speed))  # the commanded standing weight
        step = 1.0 / max(self.config.standing_engage_s * self.fps, 1.0)
        standing = target if target <= self.standing else min(target, self.standing + step)
        self.standing = standing
        upd = np.array(yp.root_update, dtype=np.float64)
        upd[[0, 2]] *= 1.0 - standing
        upd[1] *= 1.0 - standing * self.config.standing_rotation_damping
        root, new_yaw = apply_root_update(self.root, np.asarray(self.yaw), upd)
        yaw = float(new_yaw)
        # future keys: controlled (at the same times) blended with the prediction
        ft = yp.future_trajectory
        zero = np.zeros(len(ft))
        f_pos = vectors_from_root_frame(np.stack([ft[:, 0], zero, ft[:, 1]], -1), yaw) + root
        f_dir = _unit(vectors_from_root_frame(np.stack([ft[:, 2], zero, ft[:, 3]], -1), yaw))
        f_vel = vectors_from_root_frame(np.stack([ft[:, 4], zero, ft[:, 5]], -1), yaw)
        w = self.w_net
        self.f_pos = _lerp(pos[1:], f_pos, w)
        self.f_dir = _unit(_lerp(dirs[1:], f_dir, w))
        self.f_vel = _lerp(vel[1:], f_vel, w)
        self.f_act = _lerp(act[1:], yp.future_actions, w)
        self.f_act[:, 3:5] = yp.future_actions[:, 3:5]  # hand heights are not controlled: the prediction
        # pose
        p_pred, r_pred, v_pred = state_to_world(yp.pose, root, np.asarray(yaw))
        p_new = _lerp(self.pos + v_pred / self.fps, p_pred, self.config.pose_blend)
        rot = self.body.align(r_pred, p_new) if self.config.align_bones else r_pred
        pos = self.body.fk(rot, p_new[0])
        if self.config.conform_to_root:
            rot, pos, v_pred = self.body.conform(rot, pos, v_pred, root, yaw)
        self.rot, self.pos, self.vel = rot, pos, v_pred
        self.contacts = _smoothstep(yp.contacts)
        # phases: advance the previous phase by the predicted update, blend with the predicted state
        du = yp.phase_update
        ang = 2 * np.pi * self.phi + np.arctan2(du[..., 0], du[..., 1])
        adv = np.stack([np.sin(ang), np.cos(ang)], -1)
        st = yp.phase_state
        amp = np.linalg.norm(st, axis=-1)
        mix = _lerp(adv, st / np.maximum(amp, 1e-9)[..., None], self.config.phase_blend * (amp > 1e-6)[..., None])
        self.phi = np.mod(np.arctan2(mix[..., 0], mix[..., 1]) / (2 * np.pi), 1.0)
        amp = np.maximum(amp, self.amp_floor)
        self.amp = amp
        # history: shift by one frame
        for name, value in (("h_pos", root), ("h_yaw", yaw), ("h_vel", (root - self.root) * self.fps),
                            ("h_act", act[0]), ("h_con", self.contacts), ("h_phi", self.phi[0]), ("h_amp", amp[0])):
            arr = getattr(self, name)
            arr[:-1] = arr[1:]
            arr[-1] = value
        self.root, self.yaw = root, yaw
        self.frame += 1

    def run(self, controls: Iterable[Control], progress: Callable[[int], None] | None = None) -> Rollout:
        """Step through ``controls`` from the current state; the first pose is the current one."""
        poses = [self.pose()]
        for i, c in enumerate(controls):
            poses.append(self.step(c))
            if progress is not None:
                progress(i)
        return Rollout(self.character, self.fps, poses)
