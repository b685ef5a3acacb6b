"""Synthetic layouts and datasets for the evaluation tests (no real data, no trainer needed)."""

from __future__ import annotations

import numpy as np

from artimo.policy.dataset import PreparedDataset
from artimo.policy.layout import Block, Layout, Side
from artimo.policy.normalization import Normalization

JOINTS = ("Hips", "Spine", "Head", "Foot_L", "Foot_R")
STYLES = ("happy", "angry")
SENSORS = ("Foot_L", "Foot_R")


def _side(spec: list[tuple[str, list[str]]]) -> Side:
    blocks, pos = [], 0
    for name, channels in spec:
        blocks.append(Block(name, pos, pos + len(channels), tuple(channels)))
        pos += len(channels)
    return Side(pos, tuple(blocks))


def make_layout(joints=JOINTS, styles=STYLES, sensors=SENSORS) -> Layout:
    """A small but complete layout: 13 keys, pivot 6, channel names with ``k<index>`` tokens."""
    keys, pivot = 13, 6
    traj = ["pos_x", "pos_z", "dir_x", "dir_z", "vel_x", "vel_z"]
    acts = ["standing", "moving", "speed", "hand_l", "hand_r", *[f"style_{s}" for s in styles]]
    per_joint = ["px", "py", "pz", "fx", "fy", "fz", "ux", "uy", "uz", "vx", "vy", "vz"]
    x = _side(
        [
            ("trajectory", [f"traj.k{k}.{c}" for k in range(keys) for c in traj]),
            ("actions", [f"act.k{k}.{c}" for k in range(keys) for c in acts]),
            ("state", [f"state.{j}.{c}" for j in joints for c in per_joint]),
            ("contacts", [f"contact.k{k}.{s}" for k in range(pivot + 1) for s in sensors]),
            ("phases", [f"phase.k{k}.{s}.{c}" for k in range(keys) for s in sensors for c in ("x", "y")]),
        ]
    )
    y = _side(
        [
            ("root_update", ["root.dx", "root.dyaw", "root.dz"]),
            ("future_trajectory", [f"traj.k{k}.{c}" for k in range(pivot + 1, keys) for c in traj]),
            ("future_actions", [f"act.k{k}.{c}" for k in range(pivot + 1, keys) for c in acts]),
            ("pose", [f"pose.{j}.{c}" for j in joints for c in per_joint]),
            ("contacts", [f"contact.{s}" for s in sensors]),
            ("phase_update", [f"phase_update.k{k}.{s}.{c}" for k in range(pivot, keys) for s in sensors for c in "xy"]),
            ("phase_state", [f"phase_state.k{k}.{s}.{c}" for k in range(pivot, keys) for s in sensors for c in "xy"]),
        ]
    )
    return Layout(
        fps=30.0, keys=keys, pivot=pivot, span_s=1.0, joints=tuple(joints), styles=tuple(styles),
        contact_sensors=tuple(sensors), x=x, y=y,
    )


def make_dataset(n: int = 400, seed: int = 0, layout: Layout | None = None) -> PreparedDataset:
    """Random X and a Y that depends on X linearly plus noise; half the takes are validation."""
    layout = layout or make_layout()
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, layout.x.size)).astype(np.float32)
    w = rng.normal(size=(layout.x.size, layout.y.size)).astype(np.float32) / np.sqrt(layout.x.size)
    y = (x @ w + 0.1 * rng.normal(size=(n, layout.y.size))).astype(np.float32) * 2.0 + 1.0
    takes = 8
    take = np.repeat(np.arange(takes), int(np.ceil(n / takes)))[:n].astype(np.int32)
    split = (take % 2).astype(np.int8)
    norm = Normalization.fit(x[split == 0], y[split == 0])
    frame = np.concatenate([np.arange((take == t).sum()) for t in range(takes)]).astype(np.int32)
    return PreparedDataset(
        x=x, y=y, take=take, frame=frame, mirrored=np.zeros(n, bool), split=split,
        takes=tuple(f"take{t}" for t in range(takes)), layout=layout, norm=norm,
    )
