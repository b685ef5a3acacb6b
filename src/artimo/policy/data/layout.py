"""The channel layout of a prepared dataset: which slice of X and Y holds which feature.

The layout travels with the data (inside the ``.npz``) and with every checkpoint, so that models,
metrics and the run-time controller never hard-code dimensions. ``artimo prepare --describe``
prints it.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from artimo.errors import DatasetError
from artimo.policy.data.style_gaits import StyleGait, gaits_from_json, gaits_to_json

__all__ = ["X_BLOCKS", "Y_BLOCKS", "Block", "Layout", "Side"]

#: Block names of the condition X, in order.
X_BLOCKS: tuple[str, ...] = ("trajectory", "actions", "state", "contacts", "phases")
#: Block names of the output Y, in order.
Y_BLOCKS: tuple[str, ...] = (
    "root_update",
    "future_trajectory",
    "future_actions",
    "pose",
    "contacts",
    "phase_update",
    "phase_state",
)


@dataclasses.dataclass(frozen=True)
class Block:
    """One named, contiguous slice ``[start, stop)`` of a feature vector, with its channel names."""

    name: str
    start: int
    stop: int
    channels: tuple[str, ...]

    @property
    def size(self) -> int:
        """Number of channels in the block."""
        return self.stop - self.start

    @property
    def slice(self) -> slice:
        """The block as a Python slice of the feature vector."""
        return slice(self.start, self.stop)


@dataclasses.dataclass(frozen=True)
class Side:
    """The blocks of one side (X or Y); they tile ``[0, size)`` without gaps."""

    size: int
    blocks: tuple[Block, ...]

    def __getitem__(self, name: str) -> Block:
        for block in self.blocks:
            if block.name == name:
                return block
        raise DatasetError(f"layout has no block {name!r}; blocks are {[b.name for b in self.blocks]}")

    def names(self) -> tuple[str, ...]:
        """Block names in order."""
        return tuple(b.name for b in self.blocks)


@dataclasses.dataclass(frozen=True)
class Layout:
    """The full layout of a dataset: feature geometry and both sides.

    Attributes:
        fps: frame rate of the data (frames/s); run time must use the same.
        keys: number of time-series keys (13: 6 past, pivot, 6 future).
        pivot: index of the current frame among the keys.
        span_s: time covered from the first to the last key (s).
        joints: joint names of the character state, in token order.
        styles: style names, in the order of the style channels.
        contact_sensors: names of the foot contact sensors (joints).
        x: blocks of the condition X.
        y: blocks of the output Y.
        style_gaits: each style's walking and running speeds and turn rate in the training takes
            (:mod:`artimo.policy.data.style_gaits`; empty in datasets and checkpoints made before them).
    """

    fps: float
    keys: int
    pivot: int
    span_s: float
    joints: tuple[str, ...]
    styles: tuple[str, ...]
    contact_sensors: tuple[str, ...]
    x: Side
    y: Side
    version: int = 1
    style_gaits: tuple[StyleGait, ...] = ()

    def to_json(self) -> str:
        """Serialize to the JSON form stored in datasets and checkpoints."""
        def side(s: Side) -> dict[str, Any]:
            return {
                "size": s.size,
                "blocks": [
                    {"name": b.name, "start": b.start, "stop": b.stop, "channels": list(b.channels)}
                    for b in s.blocks
                ],
            }

        return json.dumps(
            {
                "version": self.version,
                "fps": self.fps,
                "keys": self.keys,
                "pivot": self.pivot,
                "span_s": self.span_s,
                "joints": list(self.joints),
                "styles": list(self.styles),
                "contact_sensors": list(self.contact_sensors),
                "x": side(self.x),
                "y": side(self.y),
                **({"style_gaits": gaits_to_json(self.style_gaits)} if self.style_gaits else {}),
            }
        )

    @classmethod
    def from_json(cls, text: str, *, where: str = "layout") -> Layout:
        """Parse and validate the JSON form; raises :class:`DatasetError` naming what is wrong."""
        try:
            d = json.loads(text)
            sides = {}
            for key, expected in (("x", X_BLOCKS), ("y", Y_BLOCKS)):
                blocks = tuple(
                    Block(b["name"], int(b["start"]), int(b["stop"]), tuple(b["channels"]))
                    for b in d[key]["blocks"]
                )
                sides[key] = Side(int(d[key]["size"]), blocks)
                _validate_side(sides[key], expected, f"{where}.{key}")
            layout = cls(
                fps=float(d["fps"]),
                keys=int(d["keys"]),
                pivot=int(d["pivot"]),
                span_s=float(d["span_s"]),
                joints=tuple(d["joints"]),
                styles=tuple(d["styles"]),
                contact_sensors=tuple(d["contact_sensors"]),
                x=sides["x"],
                y=sides["y"],
                version=int(d.get("version", 1)),
                style_gaits=gaits_from_json(d["style_gaits"], f"{where}.style_gaits") if "style_gaits" in d else (),
            )
        except DatasetError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: malformed layout JSON ({type(exc).__name__}: {exc})") from exc
        if layout.x["state"].size != 12 * len(layout.joints):
            raise DatasetError(
                f"{where}: state block has {layout.x['state'].size} channels, expected 12 per joint "
                f"x {len(layout.joints)} joints"
            )
        return layout

    def check_compatible(self, other: Layout, *, what: str = "checkpoint") -> None:
        """Raise :class:`DatasetError` unless ``other`` has the same channels as this layout."""
        if self.to_json() != other.to_json():
            diffs = []
            for side in ("x", "y"):
                a, b = getattr(self, side), getattr(other, side)
                if a.size != b.size:
                    diffs.append(f"{side} size {a.size} vs {b.size}")
                elif a.blocks != b.blocks:
                    diffs.append(f"{side} blocks differ")
            for attr in ("fps", "keys", "joints", "styles", "contact_sensors"):
                if getattr(self, attr) != getattr(other, attr):
                    diffs.append(f"{attr} differ")
            raise DatasetError(f"the {what}'s layout does not match the data: {', '.join(diffs) or 'details differ'}")


def _validate_side(side: Side, expected: tuple[str, ...], where: str) -> None:
    names = side.names()
    if names != expected:
        raise DatasetError(f"{where}: expected blocks {list(expected)}, got {list(names)}")
    pos = 0
    for b in side.blocks:
        if b.start != pos or b.stop < b.start:
            raise DatasetError(f"{where}: block {b.name!r} spans [{b.start}, {b.stop}), expected to start at {pos}")
        if len(b.channels) != b.size:
            raise DatasetError(f"{where}: block {b.name!r} names {len(b.channels)} channels for {b.size} slots")
        pos = b.stop
    if pos != side.size:
        raise DatasetError(f"{where}: blocks cover {pos} channels, size says {side.size}")
