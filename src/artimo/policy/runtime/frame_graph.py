"""One controller frame as one torch module: control, features, network and reading, batched over characters.

:class:`ControllerFrame` computes what :meth:`Controller.step
<artimo.policy.runtime.controller.Controller.step>` computes (the module docstring there lists the
four stages), for ``N`` characters at once, in torch operators that export to ONNX
(:mod:`artimo.policy.runtime.controller_export`), so that a frame of a whole crowd is one network
call and an engine needs one ONNX file and its state tensor, not Python. The Python controller
stays the reference: tests check the two frame by frame. The reading of the network's output
(pose, future keys, phases, the next state) is :mod:`artimo.policy.runtime.frame_read`.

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

Within a frame the history rows, future keys and the series of the next frame are ``(N, rows,
9 + A)`` blocks of position, direction, velocity and actions side by side (the future keys'
columns), so that sampling, blending and writing the command are a few whole-block operations;
every vector that enters or leaves the root frame goes through one :func:`rotate_rows` per
frame and direction. Joint rotations are carried as their transposes (rows: the X, Y, Z axes)
until the next state is packed. docs/onnx-controller.md gives the node counts and times.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_ops import (
    INTO_ROOT,
    atan2,
    const_left,
    lerp,
    rotate_rows,
    sin_cos,
    smoothstep,
    unit,
    yaw_coef,
)
from artimo.policy.runtime.frame_read import FrameConstants, read_frame
from artimo.policy.runtime.frame_state import StateLayout

__all__ = ["ControllerFrame"]


def _f64(a) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


def _place(rows: int, cols: int, pairs) -> np.ndarray:
    """``(rows, cols)`` 0/1 matrix with ones at ``(r, c)`` of ``pairs``."""
    m = np.zeros((rows, cols))
    for r, c in pairs:
        m[r, c] = 1.0
    return m


class ControllerFrame(nn.Module):
    """One frame of ``controller``'s loop with ``generator`` (normalized in and out, eval mode), batched.

    Args:
        controller: the reference controller (its constants, configuration and statistics are
            copied; its network and state are not used).
        generator: the network the controller's network runs (float32).
    """

    # constants (buffers, float64 but y_mean, y_std), set in __init__
    w_next: torch.Tensor
    beyond: torch.Tensor
    hist_to_series: torch.Tensor
    sc_to_series: torch.Tensor
    vel_to_pos: torch.Tensor
    root_to_series: torch.Tensor
    control_to_target: torch.Tensor
    target_stand: torch.Tensor
    target_moving: torch.Tensor
    target_time: torch.Tensor
    w_blend: torch.Tensor
    w_dir: torch.Tensor
    goal_pair: torch.Tensor
    turn_pair: torch.Tensor
    dir_keep: torch.Tensor
    dir_place: torch.Tensor
    root_rows: torch.Tensor
    x_mean: torch.Tensor
    x_std: torch.Tensor
    y_mean: torch.Tensor
    y_std: torch.Tensor

    def __init__(self, controller: Controller, generator: nn.Module) -> None:
        super().__init__()
        c, cfg = controller, controller.config
        self.generator = generator.eval()
        self.latent = int(getattr(generator, "latent_size", 0))
        self.layout = lay = StateLayout.of(c)
        self.clip, self.cfg, self.lay = float(cfg.input_clip), cfg, c.layout
        p, k, n_con = c.layout.pivot, c.layout.keys, len(c.layout.contact_sensors)
        hc, fc = lay.columns("hist"), lay.columns("fut")
        wh, wf = lay.group_width("hist"), lay.group_width("fut")
        self.n_act, self.n_con, self.pivot = 5 + len(c.styles), n_con, p
        self.hist_slice, self.hist_lead = lay.slices()["hist"], lay.lead["hist"][0]
        self.fut_slice, self.phase_slice = lay.slices()["fut"], lay.slices()["phase"]
        self.joint_slice, self.n_joints = lay.slices()["joints"], lay.lead["joints"][0]
        self.wh, self.wf, self.n_fut = wh, wf, lay.lead["fut"][0]
        self.rows = [int(i) for i in np.concatenate([c.past_idx, c.key_idx])]
        self.c_yaw, self.c_phi = hc["h_yaw"][0], hc["h_phi"][0]
        fpos, fdir, fvel, fact = (fc[n][0] for n in ("f_pos", "f_dir", "f_vel", "f_act"))
        ctl = {"velocity": 0, "speed": 3, "facing": 4, "given": 7, "styles": 8}
        a = self.n_act
        consts: dict[str, np.ndarray] = {
            "w_next": c.w_next, "beyond": c.beyond,
            # history rows -> series columns: position, velocity, actions; (sin, cos) of the yaw -> direction
            "hist_to_series": _place(wh, wf, [(hc["h_pos"][0] + i, fpos + i) for i in range(3)]
                                     + [(hc["h_vel"][0] + i, fvel + i) for i in range(3)]
                                     + [(hc["h_act"][0] + i, fact + i) for i in range(a)]),
            "sc_to_series": _place(2, wf, [(0, fdir), (1, fdir + 2)]),
            "vel_to_pos": _place(wf, wf, [(fvel + i, fpos + i) for i in range(3)]),
            "root_to_series": _place(wh, wf, [(hc["h_pos"][0] + i, fpos + i) for i in range(3)]),
        }  # fmt: skip
        n_ctl = 8 + len(c.styles)
        # the command's targets: velocity, speed, styles (first half) and the velocity for t_next (second)
        cv = _place(n_ctl, 2 * wf, [(ctl["velocity"] + i, fvel + i) for i in range(3)]
                    + [(ctl["speed"], fact + 2)] + [(ctl["styles"] + i, fact + 5 + i) for i in range(len(c.styles))]
                    + [(ctl["velocity"] + i, wf + fpos + i) for i in range(3)])
        consts["control_to_target"] = cv
        stand, moving = np.zeros(wf), np.zeros(wf)
        stand[fact], moving[fact], moving[fact + 1] = 1.0, -1.0, 1.0  # 1 - m, m
        consts["target_stand"], consts["target_moving"] = stand, moving
        tvec = np.zeros((k - p, wf))
        tvec[:, fpos : fpos + 3] = c.t_next[:, None]
        consts["target_time"] = tvec
        wb = np.zeros((k - p, wf))  # the command's blend weight per key and column (directions: separate)
        wb[:, fpos : fpos + 3], wb[:, fvel : fvel + 3] = c.w_pos, c.w_vel
        wb[:, fact : fact + 3], wb[:, fact + 5 :] = c.w_act, c.w_sty
        consts["w_blend"], consts["w_dir"] = wb, c.w_dir
        consts["goal_pair"] = _place(3, 6, [(0, 0), (2, 2), (2, 3), (0, 5)]) * np.array([1, 1, 1, -1, 1, 1.0])
        consts["turn_pair"] = _place(3, 6, [(2, 0), (0, 2), (0, 3), (1, 4), (2, 5)]) * np.array([1, 1, -1, 1, 1, 1.0])
        consts["dir_keep"] = 1.0 - _place(1, wf, [(0, fdir + i) for i in range(3)])[0]
        consts["dir_place"] = _place(3, wf, [(i, fdir + i) for i in range(3)])
        self.ctl, self.fcols = ctl, (fpos, fdir, fvel, fact)
        self._features_init(c, consts)
        for name, value in consts.items():
            self.register_buffer(name, _f64(value), persistent=False)
        self.register_buffer("x_mean", _f64(c.norm.x_mean), persistent=False)
        self.register_buffer("x_std", _f64(c.norm.x_std), persistent=False)
        self.register_buffer("y_mean", torch.from_numpy(np.asarray(c.norm.y_mean, np.float32)), persistent=False)
        self.register_buffer("y_std", torch.from_numpy(np.asarray(c.norm.y_std, np.float32)), persistent=False)
        self.read = FrameConstants(c, self.layout)

    def _features_init(self, c: Controller, consts: dict[str, np.ndarray]) -> None:
        """The constants of :meth:`_features`: which vectors are positions, and where x takes each value."""
        p, n_keys, js, a, n_con, wf, wh = self.pivot, len(self.rows), self.n_joints, self.n_act, self.n_con, \
            self.wf, self.wh
        jc = self.layout.columns("joints")
        pos0, vel0, rot0 = jc["pos"][0], jc["vel"][0], jc["rot"][0]
        # per joint: position, forward (Z column), up (Y column), velocity
        self.joint_cols = [pos0, pos0 + 1, pos0 + 2, rot0 + 2, rot0 + 5, rot0 + 8, rot0 + 1, rot0 + 4, rot0 + 7,
                           vel0, vel0 + 1, vel0 + 2]
        n_traj = 3 * n_keys  # per key: position, direction, velocity rows
        posmask = np.zeros((n_traj + 4 * js, 1))
        posmask[0:n_traj:3], posmask[n_traj::4] = 1.0, 1.0
        consts["root_rows"] = posmask
        off_a = 3 * (n_traj + 4 * js)
        off_r = off_a + n_keys * wf
        off_p = off_r + n_keys * wh
        fc = self.layout.columns("fut")
        c_con = self.layout.columns("hist")["h_con"][0]
        idx = [9 * k + 3 * v + comp for k in range(n_keys) for v in range(3) for comp in (0, 2)]
        idx += [off_a + k * wf + fc["f_act"][0] + i for k in range(n_keys) for i in range(a)]
        idx += list(range(3 * n_traj, 3 * n_traj + 12 * js))
        idx += [off_r + (p + k) * wh + c_con + i for k in range(len(self.rows) - p) for i in range(n_con)]
        idx += list(range(off_p, off_p + n_keys * n_con * 2))
        if len(idx) != c.layout.x.size:
            raise AssertionError(f"frame graph: {len(idx)} condition values, the layout has {c.layout.x.size}")
        self.x_index = idx

    # -- before the network ------------------------------------------------------------------------
    def _series(self, rows, fut, control, moving):
        """The next frame's series ``(N, K - P, 9 + A)`` with the command written in (Controller._controlled_series).

        Also returns the history rows in the series' columns ``(N, 2 P + 1, 9 + A)`` and the
        current yaw's :func:`yaw_coef` ``(N, 1, 9)``.
        """
        fpos, fdir, fvel, fact = self.fcols
        sc = sin_cos(rows[..., self.c_yaw : self.c_yaw + 1])  # (N, rows, 2) sin, cos of the yaws
        hs = rows @ self.hist_to_series + sc @ self.sc_to_series
        last = rows[:, -1:]  # (N, 1, Wh): the current root, yaw, velocity, actions
        series = const_left(self.w_next, torch.cat([hs[:, -1:], fut], 1))
        series = series + self.beyond * (fut[:, -1:] @ self.vel_to_pos)
        cmd = control[:, None] @ self.control_to_target  # (N, 1, 2 (9 + A))
        target = (cmd[..., : self.wf] + last @ self.root_to_series + self.target_stand + moving * self.target_moving
                  + cmd[..., self.wf :] * self.target_time)
        series = lerp(series, target, self.w_blend)
        dirs = unit(series[..., fdir : fdir + 3])
        ctl = control[:, None]  # (N, 1, 8 + S)
        speed, given = ctl[..., 3:4], ctl[..., 7:8] > 0.5
        goal = torch.where(given, ctl[..., 4:7], ctl[..., 0:3] / torch.clamp(speed, min=1e-3))  # (N, 1, 3)
        cs = (dirs[:, :, None] * (goal @ self.goal_pair).reshape(-1, 1, 2, 3)).sum(-1)  # (N, K - P, 2) cos, sin
        turn = self.w_dir * atan2(cs[..., 1:2], cs[..., 0:1])  # w (yaw(goal) - yaw(dir)), wrapped
        turned = ((dirs @ self.turn_pair).reshape(-1, self.n_fut + 1, 2, 3) * sin_cos(turn)[..., None]).sum(-2)
        dirs = torch.where(given | (speed > 1e-3), turned, dirs)
        series = series * self.dir_keep + dirs @ self.dir_place
        return series, hs, yaw_coef(sc[:, -1:])

    def _features(self, rows, hs, series, joints, phase, coef):
        """The raw condition ``x (N, dx)``, and (sin, cos) of ``2 pi phi`` ``(N, K - P, C, 2)`` (for the reading)."""
        p, c = self.pivot, self.n_con
        keys = torch.cat([hs[:, :p], series], 1)  # (N, K, 9 + A)
        vectors = torch.cat([keys[..., 0:9].reshape(-1, 3 * len(self.rows), 3),
                             joints[..., self.joint_cols].reshape(-1, 4 * self.n_joints, 3)], 1)
        vectors = rotate_rows(vectors - rows[:, -1:, 0:3] * self.root_rows, coef, INTO_ROOT)
        ph = torch.cat([rows[:, p : 2 * p, self.c_phi : self.c_phi + 2 * c], phase], 1)  # (N, K, 2C) phi, amp
        sc = sin_cos((2 * np.pi) * ph[..., :c, None])  # (N, K, C, 2)
        phases = sc * ph[..., c:, None]
        flat = torch.cat([vectors.flatten(1), keys.flatten(1), rows.flatten(1), phases.flatten(1)], 1)
        return flat[:, self.x_index], sc[:, p:]

    def _network(self, x: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
        """Normalize (float64, then float32 as the controller), clip, run, denormalize: ``y (N, dy)`` float32."""
        xn = ((x - self.x_mean) / self.x_std).float()
        if self.clip > 0:
            xn = torch.clamp(xn, -self.clip, self.clip)
        yn = self.generator(xn, z) if self.latent else self.generator(xn)
        return yn * self.y_std + self.y_mean

    def forward(self, state: torch.Tensor, control: torch.Tensor, z: torch.Tensor | None = None):
        """One frame: ``(state, control[, z])`` -> ``(next_state, local, translations, contacts, x, y, ok)``."""
        (h0, h1), (f0, f1), (p0, p1), (j0, j1) = self.hist_slice, self.fut_slice, self.phase_slice, self.joint_slice
        hist = state[:, h0:h1].reshape(-1, self.hist_lead, self.wh)
        rows = hist[:, self.rows]  # (N, 2 P + 1, Wh): the past keys' rows, then the contact/phase keys' rows
        fut = state[:, f0:f1].reshape(-1, self.n_fut, self.wf)
        joints = state[:, j0:j1].reshape(-1, self.n_joints, self.layout.group_width("joints"))
        phase = state[:, p0:p1].reshape(-1, self.n_fut + 1, 2 * self.n_con)
        moving = smoothstep((control[:, None, 3:4] - 0.1) / (0.4 - 0.1))  # moving_weight (N, 1, 1)
        series, hs, coef = self._series(rows, fut, control, moving)
        x, sc = self._features(rows, hs, series, joints, phase, coef)
        y = self._network(x, z)
        total = x.sum(1) + y.double().sum(1)
        ok = (total - total == 0).to(torch.float64)
        nxt, local, trans, contacts = read_frame(self.read, state, rows, joints, series, sc, moving, coef, y.double())
        return nxt, local, trans, contacts, x, y, ok
