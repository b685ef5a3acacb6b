"""One controller frame as one torch module: control, features, network and reading, batched over characters.

:class:`ControllerFrame` computes what :meth:`Controller.step
<artimo.policy.runtime.controller.Controller.step>` computes (the module docstring there lists the
four stages), for ``N`` characters at once, in torch operators that export to ONNX
(:mod:`artimo.policy.runtime.controller_export`), so that a frame of a whole crowd is one network
call and an engine needs one ONNX file and its state tensor, not Python. The Python controller
stays the reference: tests check the two frame by frame.

Tensors (float64 but the network, which runs in float32 exactly as the controller feeds it):

- ``state (N, S)``: each character's whole loop state, packed in groups by
  :class:`~artimo.policy.runtime.frame_state.StateLayout` (standing weight, joints, history with
  the current root and yaw in its last row, future keys, phases).
- ``control (N, 8 + styles)``: :data:`~artimo.policy.runtime.frame_state.CONTROL_FIELDS` of the resolved control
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

import numpy as np
import torch
from torch import nn

from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_ops import (
    atan2,
    const_left,
    cross,
    direction,
    horizontal_unit,
    lerp,
    matmat,
    mod1,
    rotation_from_cos_sin,
    smoothstep,
    turn_all,
    unit,
    vecmat,
    yaw_matrix,
)
from artimo.policy.runtime.frame_state import StateLayout

__all__ = ["ControllerFrame"]

def _f64(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


class ControllerFrame(nn.Module):
    """One frame of ``controller``'s loop with ``generator`` (normalized in and out, eval mode), batched.

    The maths is the controller's, rearranged for a small graph (onnxruntime's cost per node is
    about that of a small kernel, so the node count sets the time): rotations into and out of a
    root frame are one matrix product, angles are turned by rotating their (sin, cos) vectors
    instead of through ``atan2`` where the controller only needs those vectors again, and the
    whole skeleton's local pose is a constant scatter matrix product.

    Args:
        controller: the reference controller (its constants, configuration and statistics are
            copied; its network and state are not used).
        generator: the network the controller's network runs (float32).
    """

    # constants (buffers, float64 but y_mean, y_std), set in __init__
    w_next: torch.Tensor
    beyond: torch.Tensor
    t_next: torch.Tensor
    w_pos: torch.Tensor
    w_dir: torch.Tensor
    w_vel: torch.Tensor
    w_act: torch.Tensor
    w_sty: torch.Tensor
    w_net: torch.Tensor
    amp_floor: torch.Tensor
    bone9: torch.Tensor
    chain: torch.Tensor
    bone_mask: torch.Tensor
    above_rot: torch.Tensor
    above_pos: torch.Tensor
    x_mean: torch.Tensor
    x_std: torch.Tensor
    skew: torch.Tensor
    single_mask: torch.Tensor
    hips_mask: torch.Tensor
    scatter: torch.Tensor
    fixed_local: torch.Tensor
    fixed_trans: torch.Tensor
    hips_col: torch.Tensor
    xz: torch.Tensor
    y_only: torch.Tensor
    ex: torch.Tensor
    ez: torch.Tensor
    root_to_state: torch.Tensor
    first_row: torch.Tensor
    y_mean: torch.Tensor
    y_std: torch.Tensor

    def __init__(self, controller: Controller, generator: nn.Module) -> None:
        super().__init__()
        c, b, cfg = controller, controller.body, controller.config
        self.generator = generator.eval()
        self.latent = int(getattr(generator, "latent_size", 0))
        self.layout = StateLayout.of(c)
        self.fps, self.clip, self.cfg, self.lay = float(c.fps), float(cfg.input_clip), cfg, c.layout
        self.past_idx, self.key_idx = [int(i) for i in c.past_idx], [int(i) for i in c.key_idx]
        self.par = [int(p) for p in np.maximum(b.parent, 0)]
        self.single, self.child = [int(i) for i in b.single], [int(i) for i in b.single_child]
        turn_of = np.zeros(len(b.parent), dtype=int)
        turn_of[b.single] = np.arange(len(b.single))
        self.turn_of = [int(i) for i in turn_of]
        self.facing_idx = list(b.facing_idx)
        skew = np.zeros((3, 9))  # v @ skew = the cross-product matrix [v]_x, flattened
        for row, col, sign in ((2, 1, -1), (1, 2, 1), (2, 3, 1), (0, 5, -1), (1, 6, -1), (0, 7, 1)):
            skew[row, col] = sign
        js, jn = b.joints, len(b.start_local)
        scatter = np.zeros((jn, len(js)))  # the state joints' rows among the whole skeleton's
        scatter[js, np.arange(len(js))] = 1.0
        fixed_local = b.start_local.reshape(jn, 9).copy()
        fixed_local[js] = 0.0
        fixed_trans = c.character.translations.copy()
        fixed_trans[js[0]] = 0.0
        consts = {
            "w_next": c.w_next, "beyond": c.beyond, "t_next": c.t_next[:, None], "w_pos": c.w_pos,
            "w_dir": c.w_dir[:, 0], "w_vel": c.w_vel, "w_act": c.w_act, "w_sty": c.w_sty, "w_net": c.w_net,
            "amp_floor": c.amp_floor, "bone9": np.tile(b.bone, (1, 3)), "chain": b.chain,
            "bone_mask": (b.parent >= 0).astype(float)[:, None], "above_rot": b.above_rot,
            "above_pos": b.above_pos, "x_mean": c.norm.x_mean, "x_std": c.norm.x_std, "skew": skew,
            "single_mask": np.isin(np.arange(len(js)), b.single).astype(float)[:, None, None],
            "hips_mask": (np.arange(len(js)) == 0).astype(float)[:, None, None],
            "scatter": scatter, "fixed_local": fixed_local, "fixed_trans": fixed_trans,
            "hips_col": scatter[:, :1], "xz": np.array([1.0, 0.0, 1.0]), "y_only": np.array([0.0, 1.0, 0.0]),
            "ex": np.array([1.0, 0.0, 0.0]), "ez": np.array([0.0, 0.0, 1.0]),
        }  # fmt: skip
        lay = self.layout
        hc = lay.columns("hist")
        self.c_yaw, self.c_con, self.c_phi = hc["h_yaw"][0], hc["h_con"][0], hc["h_phi"][0]
        self.n_act, self.n_con, self.n_joints = 5 + len(c.styles), len(c.layout.contact_sensors), len(js)
        self.rows = [int(i) for i in np.concatenate([c.past_idx, c.key_idx])]
        self.xz_cols = [0, 2]
        self.joint_cols = [0, 1, 2, 8, 11, 14, 7, 10, 13, 3, 4, 5]  # position, forward (Z), up (Y), velocity
        root_to_state = np.zeros((3, 12))
        root_to_state[[0, 1, 2], [0, 1, 2]] = 1.0
        consts["root_to_state"] = root_to_state
        consts["first_row"] = np.array([1.0, 0.0, 0.0])[:, None]  # only positions are relative to the root
        for name, value in consts.items():
            self.register_buffer(name, _f64(value), persistent=False)
        self.register_buffer("y_mean", torch.from_numpy(np.asarray(c.norm.y_mean, np.float32)), persistent=False)
        self.register_buffer("y_std", torch.from_numpy(np.asarray(c.norm.y_std, np.float32)), persistent=False)

    # -- the four stages ---------------------------------------------------------------------------
    def _series(self, last, fut, ctl: dict[str, torch.Tensor], moving: torch.Tensor):
        """The next frame's series with the command written in (Controller._controlled_series).

        ``last (N, Wh)``: the history's last row (the current root, yaw, velocity, actions);
        ``fut (N, F, 9 + A)``: the future keys (position, direction, velocity, actions).
        """
        root, yaw = last[:, 0:3], last[:, self.c_yaw]
        first = torch.cat([root, direction(yaw), last[:, 3 : 6 + self.n_act]], -1)[:, None]
        series = const_left(self.w_next, torch.cat([first, fut], 1))  # (N, K - P, 9 + A)
        pos = series[..., 0:3] + self.beyond * fut[:, -1:, 6:9]
        dirs, vel, act = unit(series[..., 3:6]), series[..., 6:9], series[..., 9:]
        v_cmd, speed = ctl["velocity"][:, None], ctl["speed"]  # (N, 1, 3), (N, 1)
        pos = lerp(pos, root[:, None] + v_cmd * self.t_next, self.w_pos)
        given = ctl["facing_given"] > 0.5  # (N, 1)
        goal = torch.where(given, ctl["facing"], ctl["velocity"] / torch.clamp(speed, min=1e-3))[:, None]
        dx, dz, gx, gz = dirs[..., 0], dirs[..., 2], goal[..., 0], goal[..., 2]
        turn = self.w_dir * atan2(gx * dz - gz * dx, gx * dx + gz * dz)  # w (yaw(goal) - yaw(dir)), wrapped
        cw, sw = torch.cos(turn), torch.sin(turn)
        turned = (dx * cw + dz * sw)[..., None] * self.ex + (dz * cw - dx * sw)[..., None] * self.ez
        dirs = torch.where((given | (speed > 1e-3))[:, :, None], turned, dirs)
        vel = lerp(vel, v_cmd, self.w_vel)
        auto = torch.cat([1.0 - moving, moving, speed], -1)[:, None]
        act = torch.cat([lerp(act[..., :3], auto, self.w_act), act[..., 3:5],
                         lerp(act[..., 5:], ctl["styles"][:, None], self.w_sty)], -1)
        return pos, dirs, vel, act

    def _features(self, g, rows, pos, dirs, vel, act) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The raw condition ``x (N, dx)``, and sin, cos of ``2 pi phi`` ``(N, K - P, C)`` (for the reading).

        ``rows (N, 2 P + 1, Wh)``: the history rows of the past keys, then of the contact/phase keys.
        """
        p, a = self.lay.pivot, self.n_act
        past, keys, last = rows[:, :p], rows[:, p:], rows[:, -1]
        root = last[:, 0:3]
        r = yaw_matrix(last[:, self.c_yaw])  # (N, 3, 3)
        geo = torch.cat([torch.stack([past[..., 0:3], direction(past[..., self.c_yaw]), past[..., 3:6]], 2),
                         torch.stack([pos, dirs, vel], 2)], 1)  # (N, K, 3, 3): position, direction, velocity
        traj = vecmat(geo - root[:, None, None] * self.first_row, r[:, :, self.xz_cols]).flatten(2)
        joint = g["joints"][..., self.joint_cols] - (root @ self.root_to_state)[:, None]
        joint = vecmat(joint.reshape(-1, self.n_joints, 4, 3), r)
        ph = torch.cat([keys[:, :-1, self.c_phi : self.c_phi + 2 * self.n_con], g["phase"]], 1)  # (N, K, 2C)
        phi = 2 * np.pi * ph[..., : self.n_con]
        sp, cp = torch.sin(phi), torch.cos(phi)
        amp = ph[..., self.n_con :]
        phases = torch.stack([amp * sp, amp * cp], -1)
        con = keys[..., self.c_con : self.c_con + self.n_con]
        parts = (traj, torch.cat([past[..., 6 : 6 + a], act], 1), joint, con, phases)
        return torch.cat([q.flatten(1) for q in parts], 1), sp[:, p:], cp[:, p:]

    def _network(self, x: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
        """Normalize (float64, then float32 as the controller), clip, run, denormalize: ``y (N, dy)`` float32."""
        xn = ((x - self.x_mean) / self.x_std).float()
        if self.clip > 0:
            xn = torch.clamp(xn, -self.clip, self.clip)
        yn = self.generator(xn, z) if self.latent else self.generator(xn)
        return yn * self.y_std + self.y_mean

    def forward(self, state: torch.Tensor, control: torch.Tensor, z: torch.Tensor | None = None):
        """One frame: ``(state, control[, z])`` -> ``(next_state, local, translations, contacts, x, y, ok)``."""
        g = self._unpack(state)
        styles = control.shape[1] - 8
        ctl = dict(zip(("velocity", "speed", "facing", "facing_given", "styles"),
                       torch.split(control, [3, 1, 3, 1, styles], 1), strict=True))
        moving = smoothstep((ctl["speed"] - 0.1) / (0.4 - 0.1))  # moving_weight, default thresholds (N, 1)
        rows = g["hist"][:, self.rows]
        pos, dirs, vel, act = self._series(rows[:, -1], g["fut"], ctl, moving)
        x, sp, cp = self._features(g, rows, pos, dirs, vel, act)
        y = self._network(x, z)
        yp = self._split_y(y.double())
        new = self._read(g, rows[:, -1], yp, 1.0 - moving[:, 0], pos, dirs, vel, act)
        phi, amp = self._read_phases(sp, cp, yp)
        root, yaw = new["root"], new["yaw"]
        row = torch.cat([root, (root - rows[:, -1, 0:3]) * self.fps, act[:, 0], yaw[:, None], new["contacts"],
                         phi[:, 0], amp[:, 0]], -1)
        groups = {"misc": new["standing"][:, None], "joints": new["joints"],
                  "hist": torch.cat([g["hist"][:, 1:], row[:, None]], 1), "fut": new["fut"],
                  "phase": torch.cat([phi, amp], -1)}
        local, trans = self._local_pose(new["rot"], new["pos"])
        total = x.sum(1) + y.double().sum(1)
        ok = (total - total == 0).to(torch.float64)
        packed = torch.cat([groups[name].flatten(1) for name in self.layout.lead], 1)
        return packed, local, trans, new["contacts"], x, y, ok

    def _unpack(self, state: torch.Tensor) -> dict[str, torch.Tensor]:
        lay = self.layout
        return {group: state[:, a:b].reshape(-1, *lay.lead[group], lay.group_width(group))
                for group, (a, b) in lay.slices().items()}

    def _split_y(self, y: torch.Tensor) -> dict[str, torch.Tensor]:
        lay = self.lay
        k, p, c = lay.keys, lay.pivot, len(lay.contact_sensors)
        f = k - p - 1
        shapes = {"root_update": (3,), "future_trajectory": (f, 3, 2), "future_actions": (f, self.n_act),
                  "pose": (len(lay.joints), 4, 3), "contacts": (c,), "phase_update": (k - p, c, 2),
                  "phase_state": (k - p, c, 2)}
        return {name: y[:, lay.y[name].start : lay.y[name].stop].reshape(-1, *shape) for name, shape in shapes.items()}

    def _read(self, g, last, yp, target, pos, dirs, vel, act) -> dict[str, torch.Tensor]:
        """The new state from the output (Controller._read), but the phases; ``target``: commanded standing (N,)."""
        cfg = self.cfg
        step = 1.0 / max(cfg.standing_engage_s * self.fps, 1.0)
        old = g["misc"][:, 0]
        standing = torch.where(target <= old, target, torch.minimum(target, old + step))
        upd = yp["root_update"]
        old_root, old_yaw = last[:, 0:3], last[:, self.c_yaw]
        move = (1.0 - standing)[:, None]
        root = old_root + vecmat((upd * self.xz * move)[:, None], yaw_matrix(old_yaw).transpose(-1, -2))[:, 0]
        yaw = old_yaw + upd[:, 1] * (1.0 - standing * cfg.standing_rotation_damping)
        cy, sy = torch.cos(yaw), torch.sin(yaw)
        r_t = rotation_from_cos_sin(cy, sy).transpose(-1, -2)  # v @ r_t takes root-frame rows to the world
        fw = vecmat(yp["future_trajectory"], r_t[:, self.xz_cols])  # (N, F, 3, 3): position, direction, velocity
        w, fa = self.w_net, yp["future_actions"]
        f_act = lerp(act[:, 1:], fa, w)
        fut = torch.cat([lerp(pos[:, 1:], fw[:, :, 0] + root[:, None], w),
                         unit(lerp(dirs[:, 1:], unit(fw[:, :, 1]), w)), lerp(vel[:, 1:], fw[:, :, 2], w),
                         f_act[..., :3], fa[..., 3:5], f_act[..., 5:]], -1)
        joints = g["joints"]
        pose = self._read_pose(joints[..., 0:3], yp["pose"], root, cy, sy, r_t)
        rot, p_new, v_new = pose
        return {"root": root, "yaw": yaw, "standing": standing, "fut": fut, "rot": rot, "pos": p_new,
                "joints": torch.cat([p_new, v_new, rot.flatten(2)], -1), "contacts": smoothstep(yp["contacts"])}

    def _read_pose(self, prev, pose, root, cy, sy, r_t) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Pose from the prediction: blend, Gram-Schmidt, bone alignment, FK, conforming to the root."""
        cfg = self.cfg
        q = vecmat(pose, r_t)  # (N, Js, 4, 3): position, forward, up, velocity in the world
        p_pred, fwd, up, v_pred = q[:, :, 0] + root[:, None], q[:, :, 1], q[:, :, 2], q[:, :, 3]
        zax = unit(fwd, 1e-12)
        yax = unit(up - (up * zax).sum(-1, keepdim=True) * zax, 1e-12)
        r_pred = torch.stack([cross(yax, zax), yax, zax], -1)  # (N, Js, 3, 3), columns X, Y, Z
        p_new = lerp(prev + v_pred / self.fps, p_pred, cfg.pose_blend)
        rot = self._align(r_pred, p_new) if cfg.align_bones else r_pred
        pos = self._fk(rot, p_new[:, 0])
        if cfg.conform_to_root:
            rot, pos, v_pred = self._conform(rot, pos, v_pred, root, cy, sy)
        return rot, pos, v_pred

    def _align(self, rot: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """Body.align: turn each single-child bone toward its child's position (Rodrigues)."""
        a, c = self.single, self.child
        b = unit((rot[:, a].reshape(-1, len(a), 9) * self.bone9[c]).reshape(-1, len(a), 3, 3).sum(-1))
        d = unit(pos[:, c] - pos[:, a])
        v = cross(b, d)
        cos = (b * d).sum(-1)
        k = (v @ self.skew).reshape(-1, len(a), 3, 3)
        sc = torch.where(cos > -0.999, 1.0 / (1.0 + torch.clamp(cos, min=-0.999)), torch.zeros_like(cos))
        turn = k + matmat(k, k) * sc[..., None, None]  # Rodrigues less the identity: maps b onto d
        return rot + matmat(turn[:, self.turn_of] * self.single_mask, rot)

    def _fk(self, rot: torch.Tensor, hips: torch.Tensor) -> torch.Tensor:
        """Body.fk: positions ``(N, Js, 3)`` from global rotations and the hips ``(N, 3)``."""
        j = self.n_joints
        bones = (rot[:, self.par].reshape(-1, j, 9) * self.bone9).reshape(-1, j, 3, 3).sum(-1) * self.bone_mask
        return hips[:, None] + const_left(self.chain, bones)

    def _conform(self, rot, pos, vel, root, cy, sy):
        """Body.conform: face the root's yaw (turn about the hips' vertical), hips above ``root``."""
        lh, rh, ls, rs = (pos[:, i] for i in self.facing_idx)
        v = horizontal_unit(rh - lh) + horizontal_unit(rs - ls)
        f = horizontal_unit(torch.stack([v[:, 2], torch.zeros_like(v[:, 0]), -v[:, 0]], -1))  # (sin a, 0, cos a)
        turn = rotation_from_cos_sin(cy * f[:, 2] + sy * f[:, 0], sy * f[:, 2] - cy * f[:, 0])  # R_y(yaw - a)
        t_t = turn.transpose(-1, -2)
        hips = pos[:, 0:1]
        shift = root[:, None] * self.xz + hips * self.y_only
        return turn_all(turn, rot), vecmat(pos - hips, t_t) + shift, vecmat(vel, t_t)

    def _read_phases(self, sp, cp, yp) -> tuple[torch.Tensor, torch.Tensor]:
        """Phases advanced by the predicted update (a rotation of their (sin, cos)), blended with the state."""
        du, st = yp["phase_update"], yp["phase_state"]
        r = torch.sqrt((du * du).sum(-1))
        nz = r > 0
        r1 = torch.where(nz, r, torch.ones_like(r))
        ds = torch.where(nz, du[..., 0] / r1, torch.zeros_like(r))  # (sin, cos) of the update; atan2(0, 0) = 0
        dc = torch.where(nz, du[..., 1] / r1, torch.ones_like(r))
        adv = torch.stack([sp * dc + cp * ds, cp * dc - sp * ds], -1)
        amp = torch.sqrt((st * st).sum(-1))
        w = self.cfg.phase_blend * (amp > 1e-6).to(st.dtype)[..., None]
        mix = lerp(adv, st / torch.clamp(amp, min=1e-9)[..., None], w)
        phi = mod1(atan2(mix[..., 0], mix[..., 1]) / (2 * np.pi))
        return phi, torch.maximum(amp, self.amp_floor)

    def _local_pose(self, rot: torch.Tensor, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Body.local_pose: local rotations ``(N, J, 3, 3)`` and translations ``(N, J, 3)`` of the skeleton."""
        par_rot = torch.where(self.hips_mask > 0, self.above_rot, rot[:, self.par])  # the hips' parent: the frame above
        local = matmat(par_rot.transpose(-1, -2), rot).flatten(2)  # (N, Js, 9)
        hips_t = ((pos[:, 0] - self.above_pos) @ self.above_rot)[:, None]  # above_rot^T (p - p_above)
        all_local = (const_left(self.scatter, local) + self.fixed_local).reshape(-1, self.scatter.shape[0], 3, 3)
        return all_local, hips_t * self.hips_col + self.fixed_trans
