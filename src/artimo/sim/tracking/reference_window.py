"""The reference frames a streaming tracker can see: a few past frames, the tracked one, and the look-ahead."""

from __future__ import annotations

import mujoco
import numpy as np

from artimo.sim.humanoid.reference import Reference, reference_derivatives

__all__ = ["ReferenceWindow"]


class ReferenceWindow:
    """Reference poses by global frame number, from :attr:`first` to :attr:`last`.

    The live loop pushes one pose per frame; the tracker drops the frames it no longer needs
    (:meth:`drop_before`) and reads the window as a :class:`~artimo.sim.humanoid.reference.Reference`
    (:meth:`reference`), whose velocities and accelerations come from the same central differences as a
    whole recorded clip's (:func:`~artimo.sim.humanoid.reference.reference_derivatives`).

    Args:
        model: the tracked model (for ``mj_differentiatePos``).
        fps: the frame rate of the poses.
        past: frames kept behind the tracked one (they feed the central differences and the smoothing).
    """

    def __init__(self, model: mujoco.MjModel, fps: float, past: int = 10) -> None:
        self.model, self.fps, self.past = model, float(fps), int(past)
        self.first = 0
        self._q: list[np.ndarray] = []
        self._ref: Reference | None = None

    @property
    def last(self) -> int:
        """The global frame number of the newest pose (``first - 1`` when empty)."""
        return self.first + len(self._q) - 1

    @property
    def newest(self) -> np.ndarray:
        """(nq,) the newest pose."""
        return self._q[-1]

    def clear(self, first: int) -> None:
        """Empty the window; the next pose pushed is frame ``first``."""
        self.first, self._q, self._ref = int(first), [], None

    def push(self, qpos: np.ndarray) -> None:
        """Append the next frame's pose (nq,)."""
        self._q.append(np.array(qpos, dtype=float))
        self._ref = None

    def drop_before(self, frame: int) -> None:
        """Forget the poses older than ``past`` frames before ``frame``."""
        cut = frame - self.past - self.first
        if cut > 0:
            del self._q[:cut]
            self.first += cut
            self._ref = None

    def reference(self) -> Reference:
        """The window as a reference: frame ``first`` is its frame 0 (its time 0 s)."""
        if self._ref is None:
            qpos = np.stack(self._q)
            qvel, qacc = reference_derivatives(self.model, qpos, self.fps)
            self._ref = Reference(fps=self.fps, qpos=qpos, qvel=qvel, qacc=qacc, ground_shift=0.0, motion=None)
        return self._ref
