"""The reading half of :class:`~artimo.policy.runtime.frame_graph.ControllerFrame`: network output -> next state.

:func:`read_frame` does what ``Controller._read`` and ``Controller.pose`` do, batched over
characters and in few ONNX nodes (see :mod:`artimo.policy.runtime.frame_ops`): the root update
damped by the standing weight, the future keys blended with the prediction, the pose from the
predicted axes (Gram-Schmidt), each single-child bone turned toward its child (Rodrigues),
forward kinematics, conforming to the root, the phases advanced and blended, the history
shifted, and the whole skeleton's local pose. Joint rotations are carried as their transposes
``rt (N, Js, 9)`` (rows: the X, Y, Z axes), so that turning the pose is a product of rows like
turning its vectors; the state stores them row-major again.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from artimo.policy.runtime.controller import Controller
from artimo.policy.runtime.frame_ops import (
    atan2,
    const_left,
    homogeneous,
    lerp,
    matmat,
    mod1,
    outer9,
    sin_cos,
    smoothstep,
    unit,
    yaw_matrix,
)
from artimo.policy.runtime.frame_state import StateLayout

__all__ = ["FrameConstants", "read_frame"]

_SUM3 = np.tile(np.eye(3), (3, 1))  # (9, 3): sums the three column blocks of a transposed rotation


def _pairs(rows: int, cols: int, entries) -> np.ndarray:
    """``(rows, cols)`` matrix with ``value`` at ``(r, c)`` of ``entries`` ``(r, c, value)``."""
    m = np.zeros((rows, cols))
    for r, c, v in entries:
        m[r, c] = v
    return m


def _skeleton_constants(c: Controller) -> dict[str, np.ndarray]:
    """The body's constants (Body.align, fk, conform and local_pose) in the transposed-rotation form."""
    b = c.body
    js, jn = b.joints, len(b.start_local)
    n = len(js)
    scatter = np.zeros((jn, n))  # the state joints' rows among the whole skeleton's
    scatter[js, np.arange(n)] = 1.0
    fixed_local = b.start_local.reshape(jn, 9).copy()
    fixed_local[js] = 0.0
    fixed_trans = c.character.translations.copy()
    fixed_trans[js[0]] = 0.0
    turn_of = np.zeros(n, dtype=int)
    turn_of[b.single] = np.arange(len(b.single))
    lh, rh, ls, rs = b.facing_idx
    facing = _pairs(3 * n, 6, [(3 * rh + i, i, 1.0) for i in (0, 2)] + [(3 * lh + i, i, -1.0) for i in (0, 2)]
                    + [(3 * rs + i, 3 + i, 1.0) for i in (0, 2)] + [(3 * ls + i, 3 + i, -1.0) for i in (0, 2)])
    cross = _pairs(9, 3, [(5, 0, 1.0), (7, 0, -1.0), (6, 1, 1.0), (2, 1, -1.0), (1, 2, 1.0), (3, 2, -1.0)])
    trace = np.zeros((9, 9))
    trace[np.ix_([0, 4, 8], [0, 4, 8])] = 1.0
    skew = _pairs(3, 9, [(2, 1, -1), (1, 2, 1), (2, 3, 1), (0, 5, -1), (1, 6, -1), (0, 7, 1)])
    return {
        "scatter": scatter, "fixed_local": fixed_local, "fixed_trans": fixed_trans, "hips_col": scatter[:, :1],
        "above_rt": b.above_rot.T.reshape(9), "above_rot": b.above_rot, "above_pos": b.above_pos,
        "hips_mask": (np.arange(n) == 0).astype(float)[:, None], "chain": b.chain,
        "bone_rep": np.repeat(b.bone, 3, axis=1), "child_bone": np.repeat(b.bone[b.single_child], 3, axis=1),
        "single_mask": np.isin(np.arange(n), b.single).astype(float)[:, None], "turn_of_f": turn_of,
        "facing_diff": facing, "perp": _pairs(3, 3, [(2, 0, 1.0), (0, 2, -1.0)]),
        "turn_cs": _pairs(6, 2, [(2, 0, 1.0), (3, 0, -1.0), (5, 1, 1.0), (0, 1, 1.0)]),
        "cross": cross, "cross_dot": np.concatenate([cross, _pairs(9, 1, [(0, 0, 1), (4, 0, 1), (8, 0, 1)])], 1),
        "skew": skew, "square": np.eye(9) - trace, "sum3": _SUM3,
        "transpose9": _pairs(9, 9, [(3 * k + i, 3 * i + k, 1.0) for i in range(3) for k in range(3)]),
    }  # fmt: skip


class FrameConstants(nn.Module):
    """The constants of :func:`read_frame` (buffers, float64), from a controller and its state layout."""

    # constants (buffers, float64), set in __init__
    w_net: torch.Tensor
    dir_sel: torch.Tensor
    dir_mask: torch.Tensor
    fut_h: torch.Tensor
    pose_h: torch.Tensor
    fut_w: torch.Tensor
    pose_w: torch.Tensor
    pair_a: torch.Tensor
    pair_b: torch.Tensor
    xz: torch.Tensor
    y_only: torch.Tensor
    no_turn: torch.Tensor
    amp_floor: torch.Tensor
    adv: torch.Tensor
    scatter: torch.Tensor
    fixed_local: torch.Tensor
    fixed_trans: torch.Tensor
    hips_col: torch.Tensor
    above_rt: torch.Tensor
    above_rot: torch.Tensor
    above_pos: torch.Tensor
    hips_mask: torch.Tensor
    chain: torch.Tensor
    bone_rep: torch.Tensor
    child_bone: torch.Tensor
    single_mask: torch.Tensor
    facing_diff: torch.Tensor
    perp: torch.Tensor
    turn_cs: torch.Tensor
    cross: torch.Tensor
    cross_dot: torch.Tensor
    skew: torch.Tensor
    square: torch.Tensor
    sum3: torch.Tensor
    transpose9: torch.Tensor

    def __init__(self, c: Controller, layout: StateLayout) -> None:
        super().__init__()
        cfg, lay = c.config, c.layout
        self.fps, self.pose_blend, self.phase_blend = float(c.fps), float(cfg.pose_blend), float(cfg.phase_blend)
        self.step = 1.0 / max(cfg.standing_engage_s * c.fps, 1.0)
        self.damping, self.align, self.conform = float(cfg.standing_rotation_damping), cfg.align_bones, \
            cfg.conform_to_root
        self.n_fut, self.n_joints, self.n_act = layout.lead["fut"][0], layout.lead["joints"][0], 5 + len(c.styles)
        self.n_con, self.n_all = len(lay.contact_sensors), len(c.body.start_local)
        self.c_yaw, self.fact = layout.columns("hist")["h_yaw"][0], layout.columns("fut")["f_act"][0]
        self.y_sizes = [lay.y[b.name].stop - lay.y[b.name].start for b in lay.y.blocks]
        names = [b.name for b in lay.y.blocks]
        want = ["root_update", "future_trajectory", "future_actions", "pose", "contacts", "phase_update", "phase_state"]
        if names != want or lay.y.blocks[0].start != 0:
            raise AssertionError(f"frame graph: output blocks {names}, expected {want}")
        self.single, self.child = [int(i) for i in c.body.single], [int(i) for i in c.body.single_child]
        self.par = [int(p) for p in np.maximum(c.body.parent, 0)]
        self.hist_slice, self.wh = layout.slices()["hist"], layout.group_width("hist")
        wf = layout.group_width("fut")
        fdir = layout.columns("fut")["f_dir"][0]
        w_net = np.repeat(c.w_net, wf, axis=1)
        w_net[:, self.fact + 3 : self.fact + 5] = 1.0  # hand heights are not controlled: the prediction
        dmask = np.zeros(wf)
        dmask[fdir : fdir + 3] = 1.0
        # rows (v, w) of the predicted future keys (x, z pairs) and pose (position, forward, up, velocity)
        fut_h = _pairs(6, 12, [(2 * v, 4 * v, 1.0) for v in range(3)] + [(2 * v + 1, 4 * v + 2, 1.0) for v in range(3)])
        pose_h = _pairs(12, 16, [(3 * v + i, 4 * v + i, 1.0) for v in range(4) for i in range(3)])
        consts = {"w_net": w_net, "dir_sel": dmask[:, None], "dir_mask": dmask, "fut_h": fut_h, "pose_h": pose_h,
                  "fut_w": np.array([0, 0, 0, 1.0] + [0.0] * 8), "pose_w": np.array([0, 0, 0, 1.0] + [0.0] * 12),
                  "pair_a": _pairs(2, 4, [(0, 0, 1.0), (0, 1, 1.0), (1, 2, 1.0), (1, 3, 1.0)]),
                  "pair_b": _pairs(2, 4, [(0, 0, 1.0), (1, 1, 1.0), (0, 2, 1.0), (1, 3, 1.0)]),
                  "xz": np.array([1.0, 0.0, 1.0]),
                  "y_only": np.array([0.0, 1.0, 0.0]), "no_turn": np.array([0.0, 1.0]), "amp_floor": c.amp_floor,
                  "adv": _pairs(4, 2, [(1, 0, 1.0), (2, 0, 1.0), (3, 1, 1.0), (0, 1, -1.0)])}
        consts.update(_skeleton_constants(c))
        self.turn_of = [int(i) for i in consts.pop("turn_of_f")]
        for name, value in consts.items():
            self.register_buffer(name, torch.from_numpy(np.ascontiguousarray(value, dtype=np.float64)),
                                 persistent=False)

    def unit_dirs(self, block: torch.Tensor) -> torch.Tensor:
        """``block (N, F, 9 + A)`` with its direction columns made unit (eps 1e-9), the others as they are."""
        norm = torch.sqrt((block * block) @ self.dir_sel)  # (N, F, 1)
        return block * ((1.0 / torch.clamp(norm, min=1e-9)) * self.dir_mask + (1.0 - self.dir_mask))


def _align(k: FrameConstants, rt: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """Body.align: turn each single-child bone toward its child's position (Rodrigues), ``rt`` form."""
    b = unit((rt[:, k.single] * k.child_bone) @ k.sum3)  # the bone vector in the world
    d = unit(pos[:, k.child] - pos[:, k.single])
    vc = outer9(b, d) @ k.cross_dot  # (N, a, 4): b x d, b . d
    v, cos = vc[..., 0:3], vc[..., 3:4]
    sc = torch.where(cos > -0.999, 1.0 / (1.0 + torch.clamp(cos, min=-0.999)), 0.0)
    turn = v @ k.skew + (outer9(v, v) @ k.square) * sc  # K + K^2 / (1 + cos): Rodrigues less the identity
    return rt + matmat(rt, turn[:, k.turn_of] * k.single_mask, transpose_b=True)  # (T R)^T = R^T T^T


def _fk(k: FrameConstants, rt: torch.Tensor, hips: torch.Tensor) -> torch.Tensor:
    """Body.fk: positions ``(N, Js, 3)`` from transposed global rotations and the hips ``(N, 1, 3)``."""
    bones = (rt[:, k.par] * k.bone_rep) @ k.sum3  # R_parent @ bone, (N, Js, 3); the hips' own is on no chain
    return hips + const_left(k.chain, bones)


def _conform(k: FrameConstants, rt, pos, vel, root, sc_yaw):
    """Body.conform: face the root's yaw (turn about the hips' vertical), hips above ``root (N, 1, 3)``."""
    js = k.n_joints
    h = (pos.reshape(-1, 3 * js) @ k.facing_diff).reshape(-1, 2, 3)  # hips and shoulders, right - left, Y = 0
    v = (h / torch.clamp(torch.linalg.vector_norm(h, dim=-1, keepdim=True), min=1e-300)).sum(1, keepdim=True)
    f = v @ k.perp
    f = f / torch.clamp(torch.linalg.vector_norm(f, dim=-1, keepdim=True), min=1e-300)  # (sin a, 0, cos a)
    turn = yaw_matrix(((sc_yaw[..., :, None] * f[..., None, :]).flatten(-2)) @ k.turn_cs, transpose=True)
    hips = pos[:, 0:1]  # R_y(yaw - a)^T: rows times it are turned
    p, v_out, r = (pos - hips) @ turn, vel @ turn, rt.reshape(-1, 3 * js, 3) @ turn
    return r.reshape(-1, js, 9), p + (root * k.xz + hips * k.y_only), v_out


def _phases(k: FrameConstants, sc, du, st) -> torch.Tensor:
    """``(N, F + 1, 2, C)``: phases advanced by the predicted update (a rotation of their (sin, cos)) and
    blended, then their amplitudes (kept above the floor)."""
    du, st = du.reshape(-1, k.n_fut + 1, k.n_con, 2), st.reshape(-1, k.n_fut + 1, k.n_con, 2)
    r = torch.linalg.vector_norm(du, dim=-1, keepdim=True)
    nz = r > 0
    u = torch.where(nz, du / torch.where(nz, r, 1.0), k.no_turn)  # (sin, cos) of the update; atan2(0, 0) = 0
    adv = ((sc @ k.pair_a) * (u @ k.pair_b)) @ k.adv  # products sin ds, sin dc, cos ds, cos dc
    amp = torch.linalg.vector_norm(st, dim=-1, keepdim=True)
    mix = lerp(adv, st / torch.clamp(amp, min=1e-9), k.phase_blend * (amp > 1e-6).to(st.dtype))
    phi = mod1(atan2(mix) / (2 * np.pi))  # (N, F + 1, C, 1)
    return torch.cat([phi, torch.maximum(amp, k.amp_floor[:, None])], -1).transpose(-1, -2)


def _pose(k: FrameConstants, q, prev, root, sc_yaw):
    """Pose from the prediction ``q (N, Js, 4, 3)`` (world): Gram-Schmidt, blend, alignment, FK, conforming."""
    p_pred, fwd, up, v_pred = q[:, :, 0], q[:, :, 1], q[:, :, 2], q[:, :, 3]
    zax = unit(fwd, 1e-12)
    yax = unit(up - (up * zax).sum(-1, keepdim=True) * zax, 1e-12)
    rt = torch.cat([outer9(yax, zax) @ k.cross, yax, zax], -1)  # rows: the X, Y, Z axes
    p_new = lerp(prev + v_pred / k.fps, p_pred, k.pose_blend)
    if k.align:
        rt = _align(k, rt, p_new)
    pos = _fk(k, rt, p_new[:, 0:1])
    if k.conform:
        rt, pos, v_pred = _conform(k, rt, pos, v_pred, root, sc_yaw)
    return rt, pos, v_pred


def _local_pose(k: FrameConstants, rt: torch.Tensor, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Body.local_pose: local rotations ``(N, J, 3, 3)`` and translations ``(N, J, 3)`` of the skeleton."""
    par = torch.where(k.hips_mask > 0, k.above_rt, rt[:, k.par])  # the hips' parent: the frame above
    local = matmat(par, rt, transpose_b=True)  # R_parent^T R, row-major (N, Js, 9)
    all_local = (const_left(k.scatter, local) + k.fixed_local).reshape(-1, k.n_all, 3, 3)
    hips_t = (pos[:, 0:1] - k.above_pos) @ k.above_rot  # above_rot^T (p - p_above), (N, 1, 3)
    return all_local, hips_t * k.hips_col + k.fixed_trans


def read_frame(k: FrameConstants, state, rows, joints, series, sc, moving, sc_yaw, y):
    """The next state ``(N, S)``, local pose, translations and contacts from the output ``y (N, dy)`` (float64).

    ``rows (N, 2 P + 1, Wh)``: the history's key rows (the last: the current frame); ``joints (N,
    Js, Wj)``; ``series (N, F + 1, 9 + A)``: the controlled series; ``sc (N, F + 1, C, 2)``: (sin,
    cos) of the phases; ``moving (N, 1, 1)``; ``sc_yaw (N, 1, 2)``: sine and cosine of the current yaw.
    """
    upd, ft, fa, pose, con, du, st = torch.split(y, k.y_sizes, 1)
    last = rows[:, -1:]
    root = last[..., 0:3]  # (N, 1, 3)
    target, old = 1.0 - moving[:, 0], state[:, 0:1]  # commanded and current standing weight (N, 1)
    standing = torch.where(target <= old, target, torch.minimum(target, old + k.step))
    upd = upd[:, None]
    root_new = root + (upd * k.xz * (1.0 - standing)[:, None]) @ yaw_matrix(sc_yaw, transpose=True)
    yaw = last[..., k.c_yaw : k.c_yaw + 1] + upd[..., 1:2] * (1.0 - standing[:, None] * k.damping)  # (N, 1, 1)
    sc_new = sin_cos(yaw)
    out = homogeneous(yaw_matrix(sc_new, transpose=True), root_new)  # (v, w) @ out = v @ R^T + w root
    world = (ft.reshape(-1, k.n_fut, 6) @ k.fut_h + k.fut_w).reshape(-1, 3 * k.n_fut, 4) @ out
    q = ((pose.reshape(-1, k.n_joints, 12) @ k.pose_h + k.pose_w).reshape(-1, 4 * k.n_joints, 4) @ out)
    pred = torch.cat([world.reshape(-1, k.n_fut, 9), fa.reshape(-1, k.n_fut, k.n_act)], -1)
    fut = k.unit_dirs(lerp(series[:, 1:], k.unit_dirs(pred), k.w_net))
    rt, pos, vel = _pose(k, q.reshape(-1, k.n_joints, 4, 3), joints[..., 0:3], root_new, sc_new)
    phase = _phases(k, sc, du, st).reshape(-1, k.n_fut + 1, 2 * k.n_con)  # (N, F + 1, 2C): phi, amp
    contacts = smoothstep(con)
    row = torch.cat([root_new, (root_new - root) * k.fps, series[:, 0:1, k.fact :], yaw, contacts[:, None],
                     phase[:, 0:1]], -1).flatten(1)
    h0, h1 = k.hist_slice
    new_joints = torch.cat([pos, vel, rt @ k.transpose9], -1).flatten(1)
    nxt = torch.cat([standing, new_joints, state[:, h0 + k.wh : h1], row, fut.flatten(1), phase.flatten(1)], 1)
    local, trans = _local_pose(k, rt, pos)
    return nxt, local, trans, contacts
