"""The packed state of :class:`~artimo.policy.runtime.frame_graph.ControllerFrame`: one ``(N, S)`` float64 tensor.

Per character the state is the groups of :data:`STATE_GROUPS` one after the other, each a
``(*lead, width)`` block flattened: a group's fields are columns side by side over its leading
shape (joints, history frames, future keys), so that a frame shifts the whole history or blends
all future keys in one operation. Each field is the :class:`~artimo.policy.runtime.controller.Controller`
attribute of the same name (``h_yaw`` and ``standing`` take one column).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from artimo.policy.runtime.controller import Controller

__all__ = ["CONTROL_FIELDS", "STATE_FIELDS", "STATE_GROUPS", "StateLayout"]

#: The state groups: per character a leading shape and its fields' columns, with the Controller
#: attribute of each field (``h_yaw``, ``standing``: one column). The history holds the root and
#: yaw of the current frame in its last row.
STATE_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("misc", ("standing",)),
    ("joints", ("pos", "vel", "rot")),
    ("hist", ("h_pos", "h_vel", "h_act", "h_yaw", "h_con", "h_phi", "h_amp")),
    ("fut", ("f_pos", "f_dir", "f_vel", "f_act")),
    ("phase", ("phi", "amp")),
)
#: Every state field, in packing order.
STATE_FIELDS: tuple[str, ...] = tuple(f for _, fields in STATE_GROUPS for f in fields)
#: The resolved control of one character, in packing order, and their widths (S: styles).
CONTROL_FIELDS: tuple[tuple[str, int | str], ...] = (
    ("velocity", 3), ("speed", 1), ("facing", 3), ("facing_given", 1), ("styles", "S"),
)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """Where each state field lies in the packed ``(N, S)`` state.

    The state is the groups of :data:`STATE_GROUPS` one after the other, each flattened from
    ``(*lead, width)``: a group's fields are columns side by side over its leading shape (joints,
    history frames, future keys), so a frame shifts the whole history or blends all future keys
    in one operation.

    Attributes:
        shapes: each field's shape per character as the Controller holds it.
        lead: each group's leading shape.
    """

    shapes: dict[str, tuple[int, ...]]
    lead: dict[str, tuple[int, ...]]

    @classmethod
    def of(cls, controller: Controller) -> StateLayout:
        """The layout of ``controller``'s state (its attributes of :data:`STATE_FIELDS`)."""
        shapes = {name: tuple(np.shape(getattr(controller, name))) for name in STATE_FIELDS}
        lead = {"misc": (), "joints": shapes["pos"][:1], "hist": shapes["h_pos"][:1], "fut": shapes["f_pos"][:1],
                "phase": shapes["phi"][:1]}
        return cls(shapes, lead)

    def width(self, name: str) -> int:
        """Columns of a field within its group."""
        group = next(g for g, fields in STATE_GROUPS if name in fields)
        n_lead = len(self.lead[group])
        return int(np.prod(self.shapes[name][n_lead:], dtype=np.int64))

    def columns(self, group: str) -> dict[str, tuple[int, int]]:
        """``[start, stop)`` columns of each field of ``group``."""
        out, pos = {}, 0
        for name in dict(STATE_GROUPS)[group]:
            out[name] = (pos, pos + self.width(name))
            pos += self.width(name)
        return out

    def group_width(self, group: str) -> int:
        """Columns of ``group``."""
        return sum(self.width(n) for n in dict(STATE_GROUPS)[group])

    def slices(self) -> dict[str, tuple[int, int]]:
        """``[start, stop)`` of each group in the packed vector."""
        out, pos = {}, 0
        for group, _ in STATE_GROUPS:
            n = int(np.prod(self.lead[group], dtype=np.int64)) * self.group_width(group)
            out[group] = (pos, pos + n)
            pos += n
        return out

    @property
    def size(self) -> int:
        """Length ``S`` of one character's packed state."""
        return max(b for _, b in self.slices().values())

    def pack(self, fields: dict[str, np.ndarray], n: int) -> np.ndarray:
        """``(n, S)`` float64 from fields ``(n, *shape)`` (or ``shape``, the same for all)."""
        parts = []
        for group, names in STATE_GROUPS:
            lead = self.lead[group]
            cols = [np.broadcast_to(np.asarray(fields[f], np.float64), (n, *self.shapes[f])).reshape(n, *lead, -1)
                    for f in names]
            parts.append(np.concatenate(cols, axis=-1).reshape(n, -1))
        return np.concatenate(parts, axis=1)

    @functools.cached_property
    def _views(self) -> tuple[tuple[str, int, int, tuple[int, ...], int, int, tuple[int, ...]], ...]:
        """Per field: group start and stop, the group's ``(*lead, width)``, the field's columns and shape."""
        out = []
        for group, (a, b) in self.slices().items():
            block = (*self.lead[group], self.group_width(group))
            for name, (c0, c1) in self.columns(group).items():
                out.append((name, a, b, block, c0, c1, self.shapes[name]))
        return tuple(out)

    def unpack(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """The fields ``(N, *shape)`` of a packed state ``(N, S)``, plus ``root (N, 3)`` and ``yaw (N,)``."""
        n, out = state.shape[0], {}
        for name, a, b, block, c0, c1, shape in self._views:
            out[name] = state[:, a:b].reshape(n, *block)[..., c0:c1].reshape(n, *shape)
        out["root"], out["yaw"] = out["h_pos"][:, -1], out["h_yaw"][:, -1]
        return out

    @functools.cached_property
    def _pose_columns(self) -> tuple[np.ndarray, int, np.ndarray]:
        """Columns of the current root ``(3,)``, of its yaw and of the joint positions ``(Js, 3)``."""
        cols = {}
        for name, a, _b, block, c0, c1, _shape in self._views:
            if name in ("h_pos", "h_yaw", "pos"):
                grid = np.arange(int(np.prod(block))).reshape(block)[..., c0:c1] + a
                cols[name] = grid
        return cols["h_pos"][-1], int(cols["h_yaw"][-1, 0]), cols["pos"]

    def pose_fields(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``root (N, 3)``, ``yaw (N,)`` and joint positions ``pos (N, Js, 3)`` of a packed state (copies).

        What :meth:`unpack` gives for these three, in three index operations.
        """
        root, yaw, pos = self._pose_columns
        return state[:, root], state[:, yaw], state[:, pos]

    def controller_state(self, controller: Controller) -> dict[str, np.ndarray]:
        """The fields of ``controller``'s current state."""
        return {name: np.asarray(getattr(controller, name), dtype=np.float64) for name in self.shapes}
