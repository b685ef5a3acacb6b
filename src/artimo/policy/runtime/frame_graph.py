"""One controller frame as one torch module: control, features, network and reading, batched over characters.

:class:`ControllerFrame` computes what :meth:`Controller.step
<artimo.policy.runtime.controller.Controller.step>` computes (the module docstring there lists the
four stages), for ``N`` characters at once, in torch operators that export to ONNX
(:mod:`artimo.policy.runtime.controller_export`), so that a frame of a whole crowd is one network
call and an engine needs one ONNX file and its state tensor, not Python. The Python controller
stays the reference: tests check the two frame by frame. Styles mix by their labels only
(``ControllerConfig.style_mixing="labels"``; a controller set otherwise is refused). The reading of the network's output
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
the vectors that enter or leave the root frame are rows ``(v, w)`` (``w`` 1 for positions) times
one :func:`~artimo.policy.runtime.frame_ops.homogeneous` ``(N, 4, 3)`` matrix per character. Joint
rotations are carried as their transposes (rows: the X, Y, Z axes) until the next state is packed.
docs/onnx-controller.md and docs/tuning.md give the node counts and times.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from artimo.errors import ControlError
from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_ops import (
    atan2,
    const_left,
    homogeneous,
    lerp,
    sin_cos,
    smoothstep,
    unit,
    yaw_matrix,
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
    keys_h: torch.Tensor
    keys_w: torch.Tensor
    joints_h: torch.Tensor
    joints_w: torch.Tensor
    phase_angle: torch.Tensor
    phase_amp: torch.Tensor
    phase_quarter: torch.Tensor
    x_mean: torch.Tensor
    x_std: torch.Tensor
    y_mean: torch.Tensor
    y_std: torch.Tensor

    def __init__(self, controller: Controller, generator: nn.Module) -> None:
        super().__init__()
        c, cfg = controller, controller.config
        if cfg.style_mixing != "labels":
            raise ControlError(
                f"the controller frame graph (crowds, `artimo export-onnx --controller`) mixes styles by their labels "
                f"only; ControllerConfig.style_mixing={cfg.style_mixing!r} runs the network once per style of a mix "
                "(the Python controller: `artimo generate` of one script, `artimo play`). Use "
                "style_mixing='labels' for the graph"
            )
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
        # goal (N, 1, 3) -> (N, 3, 2) columns (-gz, 0, gx) and (gx, 0, gz): dirs @ it = sin, cos of the turn
        consts["goal_pair"] = _place(3, 6, [(2, 0), (0, 4), (0, 1), (2, 5)]) * np.array([-1, 1, 1, 1, 1, 1.0])
        consts["turn_pair"] = _place(3, 6, [(2, 0), (0, 2), (0, 3), (1, 4), (2, 5)]) * np.array([1, 1, -1, 1, 1, 1.0])
        consts["dir_keep"] = 1.0 - _place(1, wf, [(0, fdir + i) for i in range(3)])[0]
        consts["dir_place"] = _place(3, wf, [(i, fdir + i) for i in range(3)])
        self.fcols = (fpos, fdir, fvel, fact)
        self._features_init(c, consts)
        for name, value in consts.items():
            self.register_buffer(name, _f64(value), persistent=False)
        self.register_buffer("x_mean", _f64(c.norm.x_mean), persistent=False)
        self.register_buffer("x_std", _f64(c.norm.x_std), persistent=False)
        self.register_buffer("y_mean", torch.from_numpy(np.asarray(c.norm.y_mean, np.float32)), persistent=False)
        self.register_buffer("y_std", torch.from_numpy(np.asarray(c.norm.y_std, np.float32)), persistent=False)
        self.read = FrameConstants(c, self.layout)

    def _features_init(self, c: Controller, consts: dict[str, np.ndarray]) -> None:
        """The constants of :meth:`_features`: rows ``(v, w)`` of the keys and joints, the phases' angles."""
        js, n_con, wf = self.n_joints, self.n_con, self.wf
        jc, hc = self.layout.columns("joints"), self.layout.columns("hist")
        pos0, vel0, rot0 = jc["pos"][0], jc["vel"][0], jc["rot"][0]
        self.c_con, self.xz_cols = hc["h_con"][0], [0, 2]
        # per key: (position, 1), (direction, 0), (velocity, 0) from the series' columns
        fpos, fdir, fvel, _ = self.fcols
        keys_h = np.zeros((wf, 12))
        for v, col in enumerate((fpos, fdir, fvel)):
            keys_h[col : col + 3, 4 * v : 4 * v + 3] = np.eye(3)
        consts["keys_h"], consts["keys_w"] = keys_h, np.array([0, 0, 0, 1.0] + [0.0] * 8)
        # per joint: (position, 1), (forward: the Z column, 0), (up: the Y column, 0), (velocity, 0)
        joints_h = np.zeros((self.layout.group_width("joints"), 16))
        for v, cols in enumerate(([pos0, pos0 + 1, pos0 + 2], [rot0 + 2, rot0 + 5, rot0 + 8],
                                  [rot0 + 1, rot0 + 4, rot0 + 7], [vel0, vel0 + 1, vel0 + 2])):
            joints_h[cols, [4 * v, 4 * v + 1, 4 * v + 2]] = 1.0
        consts["joints_h"], consts["joints_w"] = joints_h, np.array([0, 0, 0, 1.0] + [0.0] * 12)
        # phases: (phi, amp) per contact -> 2 pi phi at (sin, cos) columns (+ pi / 2 for cos), amp at both
        angle, amp = np.zeros((2 * n_con, 2 * n_con)), np.zeros((2 * n_con, 2 * n_con))
        for i in range(n_con):
            angle[i, 2 * i : 2 * i + 2] = 2 * np.pi
            amp[n_con + i, 2 * i : 2 * i + 2] = 1.0
        consts["phase_angle"], consts["phase_amp"] = angle, amp
        consts["phase_quarter"] = np.tile([0.0, np.pi / 2], n_con)
        n_x = 6 * len(self.rows) + len(self.rows) * self.n_act + 12 * js + (len(self.rows) - self.pivot) * n_con \
            + len(self.rows) * 2 * n_con
        if n_x != c.layout.x.size:
            raise AssertionError(f"frame graph: {n_x} condition values, the layout has {c.layout.x.size}")

    # -- before the network ------------------------------------------------------------------------
    def _series(self, rows, fut, control, moving):
        """The next frame's series ``(N, K - P, 9 + A)`` with the command written in (Controller._controlled_series).

        Also returns the history rows in the series' columns ``(N, 2 P + 1, 9 + A)`` and the
        sine and cosine of the current yaw ``(N, 1, 2)``.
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
        sc_turn = dirs @ (goal @ self.goal_pair).reshape(-1, 3, 2)  # (N, K - P, 2) |goal| (sin, cos) of the turn
        turn = self.w_dir * atan2(sc_turn)  # w (yaw(goal) - yaw(dir)), wrapped
        turned = ((dirs @ self.turn_pair).reshape(-1, self.n_fut + 1, 2, 3) * sin_cos(turn)[..., None]).sum(-2)
        dirs = torch.where(given | (speed > 1e-3), turned, dirs)
        series = series * self.dir_keep + dirs @ self.dir_place
        return series, hs, sc[:, -1:]

    def _features(self, rows, hs, series, joints, phase, sc_yaw):
        """The raw condition ``x (N, dx)``, and (sin, cos) of ``2 pi phi`` ``(N, K - P, C, 2)`` (for the reading).

        Positions less the root and every vector turned into the root frame: rows ``(v, w)`` times
        one ``(N, 4, 3)`` matrix per character.
        """
        p, c = self.pivot, self.n_con
        keys = torch.cat([hs[:, :p], series], 1)  # (N, K, 9 + A)
        rot = yaw_matrix(sc_yaw)
        into = homogeneous(rot, -(rows[:, -1:, 0:3] @ rot))  # (v - w root) @ R
        traj = (keys @ self.keys_h + self.keys_w).reshape(-1, 3 * len(self.rows), 4) @ into[..., self.xz_cols]
        state = (joints @ self.joints_h + self.joints_w).reshape(-1, 4 * self.n_joints, 4) @ into
        ph = torch.cat([rows[:, p : 2 * p, self.c_phi : self.c_phi + 2 * c], phase], 1)  # (N, K, 2C) phi, amp
        sc = torch.sin(ph @ self.phase_angle + self.phase_quarter)  # (N, K, 2C): sin, cos of 2 pi phi per contact
        phases = sc * (ph @ self.phase_amp)
        parts = (traj, keys[..., self.fcols[3] :], state, rows[:, p:, self.c_con : self.c_con + c], phases)
        return torch.cat([q.flatten(1) for q in parts], 1), sc[:, p:].reshape(-1, len(self.rows) - p, c, 2)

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
        series, hs, sc_yaw = self._series(rows, fut, control, moving)
        x, sc = self._features(rows, hs, series, joints, phase, sc_yaw)
        y = self._network(x, z)
        total = x.sum(1) + y.double().sum(1)
        ok = (total - total == 0).to(torch.float64)
        nxt, local, trans, contacts = read_frame(self.read, state, rows, joints, series, sc, moving, sc_yaw, y.double())
        return nxt, local, trans, contacts, x, y, ok
