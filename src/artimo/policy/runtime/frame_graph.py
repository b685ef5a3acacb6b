"""One controller frame as one torch module: control, features, network and reading, batched over characters.

:class:`ControllerFrame` computes what :meth:`Controller.step
<artimo.policy.runtime.controller.Controller.step>` computes (the module docstring there lists the
four stages), for ``N`` characters at once, in torch operators that export to ONNX
(:mod:`artimo.policy.runtime.controller_export`), so that a frame of a whole crowd is one network
call and an engine needs one ONNX file and its state tensor, not Python. The Python controller
stays the reference: tests check the two frame by frame.

Tensors (float64 but the network, which runs in float32 exactly as the controller feeds it):

- ``state (N, S)``: each character's whole loop state packed by :class:`StateLayout`
  (:data:`STATE_FIELDS`: root, yaw, standing weight, pose, past series, future keys, phases).
- ``control (N, 8 + styles)``: :data:`CONTROL_FIELDS` of the resolved control
  (:func:`~artimo.control.command.resolve_control`): world velocity (m/s), speed (m/s), facing
  direction and a 0/1 flag for "facing given", style weights.
- ``z (N, latent)``: latent models only, the per-frame draw of each character.

Outputs: ``next_state (N, S)``, ``local (N, J, 3, 3)`` and ``translations (N, J, 3)`` (the whole
skeleton's local pose, as :meth:`Controller.pose`), ``contacts (N, C)``, ``x (N, dx)`` (the raw
condition), ``y (N, dy)`` (the denormalized output, float32) and ``ok (N,)`` (1 where ``x`` and
``y`` are finite; the Python controller raises there and so does :class:`CrowdController
<artimo.policy.runtime.crowd.CrowdController>`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import nn

from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_ops import (
    atan2,
    cross,
    horizontal_unit,
    lerp,
    mod1,
    smoothstep,
    unit,
    wrap_angle,
    yaw_matrix,
)

__all__ = ["CONTROL_FIELDS", "STATE_FIELDS", "ControllerFrame", "StateLayout"]

#: The loop state of one character, in packing order, with the Controller attribute of each.
STATE_FIELDS: tuple[str, ...] = (
    "root", "yaw", "standing", "pos", "rot", "vel", "h_pos", "h_yaw", "h_vel", "h_act", "h_con", "h_phi",
    "h_amp", "f_pos", "f_dir", "f_vel", "f_act", "phi", "amp",
)  # fmt: skip
#: The resolved control of one character, in packing order, and their widths (S: styles).
CONTROL_FIELDS: tuple[tuple[str, int | str], ...] = (
    ("velocity", 3), ("speed", 1), ("facing", 3), ("facing_given", 1), ("styles", "S"),
)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """Where each state field lies in the packed ``(N, S)`` state: ``shapes[name]`` per character."""

    shapes: dict[str, tuple[int, ...]]

    @classmethod
    def of(cls, controller: Controller) -> StateLayout:
        """The layout of ``controller``'s state (its attributes of :data:`STATE_FIELDS`)."""
        return cls({name: tuple(np.shape(getattr(controller, name))) for name in STATE_FIELDS})

    def slices(self) -> dict[str, tuple[int, int]]:
        """``[start, stop)`` of each field in the packed vector."""
        out, pos = {}, 0
        for name, shape in self.shapes.items():
            n = int(np.prod(shape, dtype=np.int64))
            out[name] = (pos, pos + n)
            pos += n
        return out

    @property
    def size(self) -> int:
        """Length ``S`` of one character's packed state."""
        return sum(int(np.prod(s, dtype=np.int64)) for s in self.shapes.values())

    def pack(self, fields: dict[str, np.ndarray], n: int) -> np.ndarray:
        """``(n, S)`` float64 from fields ``(n, *shape)`` (or ``shape``, the same for all)."""
        parts = []
        for name, shape in self.shapes.items():
            a = np.asarray(fields[name], dtype=np.float64)
            parts.append(np.broadcast_to(a, (n, *shape)).reshape(n, -1))
        return np.concatenate(parts, axis=1)

    def unpack(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """Views ``(N, *shape)`` of the fields of a packed state ``(N, S)``."""
        n = state.shape[0]
        return {name: state[:, a:b].reshape(n, *self.shapes[name]) for name, (a, b) in self.slices().items()}

    def controller_state(self, controller: Controller) -> dict[str, np.ndarray]:
        """The fields of ``controller``'s current state."""
        return {name: np.asarray(getattr(controller, name), dtype=np.float64) for name in self.shapes}


def _f64(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


class ControllerFrame(nn.Module):
    """One frame of ``controller``'s loop with ``generator`` (normalized in and out, eval mode), batched.

    Args:
        controller: the reference controller (its constants, configuration and statistics are
            copied; its network and state are not used).
        generator: the network the controller's network runs (float32).
    """

    def __init__(self, controller: Controller, generator: nn.Module) -> None:
        super().__init__()
        c, b, cfg = controller, controller.body, controller.config
        self.generator = generator.eval()
        self.latent = int(getattr(generator, "latent_size", 0))
        self.layout = StateLayout.of(c)
        self.fps, self.clip = float(c.fps), float(cfg.input_clip)
        self.cfg = cfg
        self.past_idx, self.key_idx = [int(i) for i in c.past_idx], [int(i) for i in c.key_idx]
        consts = {
            "w_next": c.w_next, "beyond": c.beyond, "t_next": c.t_next[:, None], "w_pos": c.w_pos, "w_dir": c.w_dir,
            "w_vel": c.w_vel, "w_act": c.w_act, "w_sty": c.w_sty, "w_net": c.w_net, "amp_floor": c.amp_floor,
            "bone": b.bone[:, :, None], "chain": b.chain, "above_rot_t": b.above_rot.T, "above_pos": b.above_pos,
            "bone_mask": (b.parent >= 0).astype(float)[:, None],
            "x_mean": c.norm.x_mean, "x_std": c.norm.x_std,
        }  # fmt: skip
        for name, value in consts.items():
            self.register_buffer(name, _f64(value), persistent=False)
        self.register_buffer("y_mean", torch.from_numpy(np.asarray(c.norm.y_mean, np.float32)), persistent=False)
        self.register_buffer("y_std", torch.from_numpy(np.asarray(c.norm.y_std, np.float32)), persistent=False)
        self.par = [int(p) for p in np.maximum(b.parent, 0)]
        self.single, self.child = [int(i) for i in b.single], [int(i) for i in b.single_child]
        turn_of = np.full(len(b.parent), len(b.single))
        turn_of[b.single] = np.arange(len(b.single))
        self.turn_of = [int(i) for i in turn_of]  # row of each joint's turn (the last row: identity)
        self.facing_idx = list(b.facing_idx)
        # the whole skeleton's local pose: the state joints' rows gathered among the fixed rows
        js = b.joints
        fixed = [j for j in range(len(b.start_local)) if j not in set(js.tolist())]
        self.register_buffer("fixed_local", _f64(b.start_local[fixed]), persistent=False)
        self.register_buffer("fixed_trans", _f64(c.character.translations[fixed]), persistent=False)
        self.register_buffer("bone_trans", _f64(b.bone[1:]), persistent=False)  # translations of js[1:]
        order = np.empty(len(b.start_local), dtype=int)
        order[fixed] = np.arange(len(fixed))
        order[js] = len(fixed) + np.arange(len(js))
        self.pose_order = [int(i) for i in order]
        self.lay = c.layout

    # -- the four stages ---------------------------------------------------------------------------
    def _series(self, s: dict[str, torch.Tensor], ctl: dict[str, torch.Tensor]):
        """The next frame's series with the command written in (Controller._controlled_series)."""
        w = self.w_next
        yaw = s["yaw"]
        h_dir = torch.stack([torch.sin(yaw), torch.zeros_like(yaw), torch.cos(yaw)], -1)
        vel = w @ torch.cat([s["h_vel"][:, -1:], s["f_vel"]], 1)
        pos = w @ torch.cat([s["root"][:, None], s["f_pos"]], 1) + self.beyond * s["f_vel"][:, -1:]
        dirs = unit(w @ torch.cat([h_dir[:, None], s["f_dir"]], 1))
        act = w @ torch.cat([s["h_act"][:, -1:], s["f_act"]], 1)
        v_cmd, speed = ctl["velocity"][:, None], ctl["speed"]  # (N, 1, 3), (N, 1)
        pos = lerp(pos, s["root"][:, None] + v_cmd * self.t_next, self.w_pos)
        given = ctl["facing_given"] > 0.5  # (N, 1)
        goal = torch.where(given, ctl["facing"], ctl["velocity"] / torch.clamp(speed, min=1e-3))
        use = (given | (speed > 1e-3))[:, :, None]
        cur = atan2(dirs[..., 0], dirs[..., 2])
        new = cur + self.w_dir[:, 0] * wrap_angle(atan2(goal[:, 0:1], goal[:, 2:3]) - cur)
        turned = torch.stack([torch.sin(new), torch.zeros_like(new), torch.cos(new)], -1)
        dirs = torch.where(use, turned, dirs)
        vel = lerp(vel, v_cmd, self.w_vel)
        moving = self._moving(speed)
        auto = torch.cat([1.0 - moving, moving, speed], -1)[:, None]
        act = torch.cat([lerp(act[..., :3], auto, self.w_act), act[..., 3:5],
                         lerp(act[..., 5:], ctl["styles"][:, None], self.w_sty)], -1)
        return pos, dirs, vel, act

    @staticmethod
    def _moving(speed: torch.Tensor) -> torch.Tensor:
        """:func:`~artimo.policy.data.actions.moving_weight` with the default thresholds (0.1, 0.4 m/s)."""
        return smoothstep((speed - 0.1) / (0.4 - 0.1))

    def _features(self, s, pos, dirs, vel, act) -> torch.Tensor:
        """The raw condition ``x (N, dx)`` (trajectory, actions, state, contacts, phases)."""
        n = pos.shape[0]
        pi, ki = self.past_idx, self.key_idx
        r = yaw_matrix(s["yaw"])  # (N, 3, 3)
        hy = s["h_yaw"][:, pi]
        h_dirs = torch.stack([torch.sin(hy), torch.zeros_like(hy), torch.cos(hy)], -1)
        root = s["root"][:, None]
        tp = (torch.cat([s["h_pos"][:, pi], pos], 1) - root) @ r
        td = torch.cat([h_dirs, dirs], 1) @ r
        tv = torch.cat([s["h_vel"][:, pi], vel], 1) @ r
        traj = torch.stack([tp[..., 0], tp[..., 2], td[..., 0], td[..., 2], tv[..., 0], tv[..., 2]], -1)
        acts = torch.cat([s["h_act"][:, pi], act], 1)
        rot = s["rot"]
        state = torch.cat([(s["pos"] - root) @ r, rot[..., 2] @ r, rot[..., 1] @ r, s["vel"] @ r], -1)
        phi = 2 * np.pi * torch.cat([s["h_phi"][:, ki[:-1]], s["phi"]], 1)
        amp = torch.cat([s["h_amp"][:, ki[:-1]], s["amp"]], 1)[..., None]
        phases = amp * torch.stack([torch.sin(phi), torch.cos(phi)], -1)
        parts = (traj, acts, state, s["h_con"][:, ki], phases)
        return torch.cat([p.reshape(n, -1) for p in parts], 1)

    def _network(self, x: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
        """Normalize (float64, then float32 as the controller), clip, run, denormalize: ``y (N, dy)`` float32."""
        xn = ((x - self.x_mean) / self.x_std).float()
        if self.clip > 0:
            xn = torch.clamp(xn, -self.clip, self.clip)
        yn = self.generator(xn, z) if self.latent else self.generator(xn)
        return yn * self.y_std + self.y_mean

    def forward(self, state: torch.Tensor, control: torch.Tensor, z: torch.Tensor | None = None):
        """One frame: ``(state, control[, z])`` -> ``(next_state, local, translations, contacts, x, y, ok)``."""
        s = self._unpack(state)
        styles = control.shape[1] - 8
        ctl = dict(zip(("velocity", "speed", "facing", "facing_given", "styles"),
                       torch.split(control, [3, 1, 3, 1, styles], 1), strict=True))
        pos, dirs, vel, act = self._series(s, ctl)
        x = self._features(s, pos, dirs, vel, act)
        y = self._network(x, z)
        new = self._read(s, y.double(), ctl, pos, dirs, vel, act)
        local, trans = self._local_pose(new["rot"], new["pos"])
        ok = ((x - x == 0).all(1) & (y - y == 0).all(1)).to(torch.float64)
        packed = torch.cat([new[name].reshape(state.shape[0], -1) for name in self.layout.shapes], 1)
        return packed, local, trans, new["contacts"], x, y, ok

    def _unpack(self, state: torch.Tensor) -> dict[str, torch.Tensor]:
        n = state.shape[0]
        return {name: state[:, a:b].reshape(n, *self.layout.shapes[name])
                for name, (a, b) in self.layout.slices().items()}

    def _split_y(self, y: torch.Tensor) -> dict[str, torch.Tensor]:
        lay, n = self.lay, y.shape[0]
        k, p, c = lay.keys, lay.pivot, len(lay.contact_sensors)
        shapes = {"root_update": (3,), "future_trajectory": (k - p - 1, 6), "future_actions": (k - p - 1, -1),
                  "pose": (len(lay.joints), 12), "contacts": (c,), "phase_update": (k - p, c, 2),
                  "phase_state": (k - p, c, 2)}
        return {name: y[:, lay.y[name].start : lay.y[name].stop].reshape(n, *shape) for name, shape in shapes.items()}

    def _read(self, s, y, ctl, pos, dirs, vel, act) -> dict[str, torch.Tensor]:
        """The new state from the output (Controller._read)."""
        cfg, yp = self.cfg, self._split_y(y)
        target = 1.0 - self._moving(ctl["speed"][:, 0])
        step = 1.0 / max(cfg.standing_engage_s * self.fps, 1.0)
        standing = torch.where(target <= s["standing"], target, torch.minimum(target, s["standing"] + step))
        upd = yp["root_update"]
        move = (1.0 - standing)[:, None]
        u_yaw = upd[:, 1] * (1.0 - standing * cfg.standing_rotation_damping)
        local = torch.cat([upd[:, 0:1] * move, torch.zeros_like(move), upd[:, 2:3] * move], 1)
        root = s["root"] + (local[:, None] @ yaw_matrix(s["yaw"]).transpose(-1, -2))[:, 0]
        yaw = s["yaw"] + u_yaw
        r_t = yaw_matrix(yaw).transpose(-1, -2)  # (N, 3, 3): v @ r_t takes root-frame rows to the world
        ft, w = yp["future_trajectory"], self.w_net
        zf = torch.zeros_like(ft[..., :1])
        f_pos = torch.cat([ft[..., 0:1], zf, ft[..., 1:2]], -1) @ r_t + root[:, None]
        f_dir = unit(torch.cat([ft[..., 2:3], zf, ft[..., 3:4]], -1) @ r_t)
        f_vel = torch.cat([ft[..., 4:5], zf, ft[..., 5:6]], -1) @ r_t
        fa = yp["future_actions"]
        f_act = lerp(act[:, 1:], fa, w)
        new = {"root": root, "yaw": yaw, "standing": standing, "f_pos": lerp(pos[:, 1:], f_pos, w),
               "f_dir": unit(lerp(dirs[:, 1:], f_dir, w)), "f_vel": lerp(vel[:, 1:], f_vel, w),
               "f_act": torch.cat([f_act[..., :3], fa[..., 3:5], f_act[..., 5:]], -1)}
        new.update(self._read_pose(s, yp["pose"], root, yaw, r_t))
        new.update(self._read_phases(s, yp))
        new["contacts"] = smoothstep(yp["contacts"])
        hist = {"h_pos": root, "h_yaw": yaw, "h_vel": (root - s["root"]) * self.fps, "h_act": act[:, 0],
                "h_con": new["contacts"], "h_phi": new["phi"][:, 0], "h_amp": new["amp"][:, 0]}
        for name, value in hist.items():
            new[name] = torch.cat([s[name][:, 1:], value[:, None]], 1)
        return new

    def _read_pose(self, s, pose, root, yaw, r_t) -> dict[str, torch.Tensor]:
        """Pose from the prediction: blend, Gram-Schmidt, bone alignment, FK, conforming to the root."""
        cfg = self.cfg
        p_pred = pose[..., 0:3] @ r_t + root[:, None]
        fwd, up, v_pred = pose[..., 3:6] @ r_t, pose[..., 6:9] @ r_t, pose[..., 9:12] @ r_t
        zax = unit(fwd, 1e-12)
        yax = unit(up - (up * zax).sum(-1, keepdim=True) * zax, 1e-12)
        r_pred = torch.stack([cross(yax, zax), yax, zax], -1)  # (N, Js, 3, 3), columns X, Y, Z
        p_new = lerp(s["pos"] + v_pred / self.fps, p_pred, cfg.pose_blend)
        rot = self._align(r_pred, p_new) if cfg.align_bones else r_pred
        pos = self._fk(rot, p_new[:, 0])
        if cfg.conform_to_root:
            rot, pos, v_pred = self._conform(rot, pos, v_pred, root, yaw)
        return {"rot": rot, "pos": pos, "vel": v_pred}

    def _align(self, rot: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """Body.align: turn each single-child bone toward its child's position (Rodrigues)."""
        a, c = self.single, self.child
        b = unit((rot[:, a] @ self.bone[c])[..., 0])
        d = unit(pos[:, c] - pos[:, a])
        v = cross(b, d)
        cos = (b * d).sum(-1)
        zero = torch.zeros_like(cos)
        k = torch.stack([torch.stack([zero, -v[..., 2], v[..., 1]], -1), torch.stack([v[..., 2], zero, -v[..., 0]], -1),
                         torch.stack([-v[..., 1], v[..., 0], zero], -1)], -2)
        sc = torch.where(cos > -0.999, 1.0 / (1.0 + torch.clamp(cos, min=-0.999)), zero)[..., None, None]
        eye = torch.eye(3, dtype=rot.dtype)
        turn = eye + k + (k @ k) * sc  # (N, Na, 3, 3)
        turns = torch.cat([turn, eye.expand(rot.shape[0], 1, 3, 3)], 1)[:, self.turn_of]
        return turns @ rot

    def _fk(self, rot: torch.Tensor, hips: torch.Tensor) -> torch.Tensor:
        """Body.fk: positions ``(N, Js, 3)`` from global rotations and the hips ``(N, 3)``."""
        bones = (rot[:, self.par] @ self.bone)[..., 0] * self.bone_mask
        return hips[:, None] + self.chain @ bones

    def _conform(self, rot, pos, vel, root, yaw):
        """Body.conform: face ``yaw`` (turn about the hips' vertical), hips above ``root``."""
        lh, rh, ls, rs = (pos[:, i] for i in self.facing_idx)
        v = horizontal_unit(rh - lh) + horizontal_unit(rs - ls)
        fwd = horizontal_unit(torch.stack([v[:, 2], torch.zeros_like(v[:, 0]), -v[:, 0]], -1))
        d = wrap_angle(yaw - atan2(fwd[:, 0], fwd[:, 2]))
        turn = yaw_matrix(d)  # R_y(d)
        t_t = turn.transpose(-1, -2)
        hips = pos[:, 0:1]
        shift = torch.stack([root[:, 0], hips[:, 0, 1], root[:, 2]], -1)[:, None]
        return turn[:, None] @ rot, (pos - hips) @ t_t + shift, vel @ t_t

    def _read_phases(self, s, yp) -> dict[str, torch.Tensor]:
        du, st = yp["phase_update"], yp["phase_state"]
        ang = 2 * np.pi * s["phi"] + atan2(du[..., 0], du[..., 1])
        adv = torch.stack([torch.sin(ang), torch.cos(ang)], -1)
        amp = torch.sqrt((st * st).sum(-1))
        w = self.cfg.phase_blend * (amp > 1e-6).to(st.dtype)[..., None]
        mix = lerp(adv, st / torch.clamp(amp, min=1e-9)[..., None], w)
        phi = mod1(atan2(mix[..., 0], mix[..., 1]) / (2 * np.pi))
        return {"phi": phi, "amp": torch.maximum(amp, self.amp_floor)}

    def _local_pose(self, rot: torch.Tensor, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Body.local_pose: local rotations ``(N, J, 3, 3)`` and translations ``(N, J, 3)`` of the skeleton."""
        n = rot.shape[0]
        par_rot = rot[:, self.par]
        local = par_rot.transpose(-1, -2) @ rot
        local = torch.cat([(self.above_rot_t @ rot[:, 0])[:, None], local[:, 1:]], 1)
        hips_t = ((pos[:, 0] - self.above_pos) @ self.above_rot_t.T)[:, None]
        trans = torch.cat([hips_t, self.bone_trans.expand(n, -1, -1)], 1)
        all_local = torch.cat([self.fixed_local.expand(n, -1, -1, -1), local], 1)[:, self.pose_order]
        all_trans = torch.cat([self.fixed_trans.expand(n, -1, -1), trans], 1)[:, self.pose_order]
        return all_local, all_trans
