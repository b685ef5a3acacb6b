"""Extra characters in the viewer: a few generated characters beside the player, each on its own script.

``artimo play --extra SCRIPT.json`` (repeatable) adds characters driven by control scripts (the format
of ``artimo generate``; each loops when it ends). All of them advance together in one batched call of
the controller's frame graph (:class:`~artimo.policy.runtime.crowd.CrowdController`), each with its
own control, style mix and seed, and are drawn kinematically (no physics) as tinted copies of the
humanoid's geoms, ``spacing`` metres apart beside the player's start. The player's body, its tracking
and its reference are untouched.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from artimo.control.command import Control
from artimo.control.script import ControlScript
from artimo.errors import ControlError
from artimo.sim.humanoid.model import Humanoid
from artimo.sim.live.tracking import pose_to_qpos

__all__ = ["ExtraCharacters", "ExtrasConfig"]


@dataclass(frozen=True)
class ExtrasConfig:
    """Where and how the extra characters are drawn.

    Attributes:
        spacing: m between neighbouring characters along the world's -x axis (the player is at 0).
        rgba: their colour (green, unlike the blue body and the orange ghost).
        max_characters: at most this many (each costs a share of the frame and of the scene's geoms).
    """

    spacing: float = 1.5
    rgba: tuple[float, float, float, float] = (0.25, 0.75, 0.35, 0.85)
    max_characters: int = 8


class ExtraCharacters:
    """Characters driven by scripts, advanced by one crowd call per frame.

    Args:
        crowd: a crowd of ``len(scripts)`` characters of the model whose skeleton ``humanoid`` was built
            from (:func:`artimo.policy.runtime.crowd.load_crowd`).
        humanoid: the player's humanoid model (the extras are drawn with its geoms).
        scripts: one control script per character.
        lift: m added to every character's root height (the player's start lift, so they stand on the floor).
        config: placement and colour.
    """

    def __init__(self, crowd, humanoid: Humanoid, scripts: Sequence[ControlScript], lift: float = 0.0,
                 config: ExtrasConfig = ExtrasConfig()) -> None:
        if not scripts:
            raise ControlError("extra characters: no scripts given")
        if len(scripts) > config.max_characters:
            raise ControlError(f"extra characters: {len(scripts)} scripts, at most {config.max_characters}")
        if crowd.count != len(scripts):
            raise ControlError(f"extra characters: a crowd of {crowd.count} for {len(scripts)} scripts")
        self.crowd, self.humanoid, self.scripts, self.lift, self.config = crowd, humanoid, list(scripts), lift, config
        self.offsets = [(-config.spacing * (i + 1), 0.0, 0.0) for i in range(len(scripts))]
        self.reset()

    @property
    def count(self) -> int:
        return len(self.scripts)

    def reset(self) -> None:
        """Every character back to the start pose and the beginning of its script."""
        self.crowd.reset()
        self._controls: list[Iterator[Control]] = [s.controls(self.crowd.controller.fps) for s in self.scripts]
        self.qpos: list[np.ndarray] = []
        self._to_qpos(self.crowd.poses)

    def _next(self, i: int) -> Control:
        try:
            return next(self._controls[i])
        except StopIteration:  # the script ended: it starts over
            self._controls[i] = self.scripts[i].controls(self.crowd.controller.fps)
            return next(self._controls[i])

    def _to_qpos(self, poses) -> None:
        """Each character's qpos (nq,), hinges continuous with its previous one."""
        previous: list[np.ndarray | None] = list(self.qpos) or [None] * self.count
        self.qpos = []
        for i, prev in enumerate(previous):
            p = poses.pose(i)
            q = pose_to_qpos(self.humanoid, p.rotations, p.translations, prev)
            q[2] += self.lift
            self.qpos.append(q)

    def step(self) -> list[np.ndarray]:
        """Advance every character one frame under its script's next control; returns their qpos (nq,) each."""
        poses = self.crowd.step([self._next(i) for i in range(self.count)])
        self._to_qpos(poses)
        return [q.copy() for q in self.qpos]

    def roots(self) -> list[list[float]]:
        """Each character's root (x, y) in the world as drawn (its offset included), m."""
        return [[round(float(q[0] + o[0]), 4), round(float(q[1] + o[1]), 4)]
                for q, o in zip(self.qpos, self.offsets, strict=True)]
