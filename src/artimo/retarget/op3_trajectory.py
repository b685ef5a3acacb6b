"""What the OP3 retargeting returns: one frame (:class:`Op3Frame`) or a whole clip (:class:`Op3Trajectory`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Op3Frame", "Op3Trajectory"]


@dataclass(frozen=True)
class Op3Frame:
    """One retargeted frame.

    Attributes:
        state: (26,) base position m, base roll-pitch-yaw rad, joints rad (JOINT_NAMES order).
        iterations: solver iterations (Gauss-Newton: residual evaluations; IPOPT: its count).
        cost: final cost ``|r|^2``.
        keypoint_errors: (K,) m, distance of each keypoint to its (pinned) target.
        pinned: (4,) bool, foot points pinned this frame (FOOT_CONTACTS order).
        targets: (K, 3) m, the keypoint targets used (pins applied).
        solve_time: s, wall time of the call: the solve for :meth:`Op3Retargeter.solve`, targets,
            contacts and solve for :meth:`Op3Retargeter.step`.
    """

    state: np.ndarray
    iterations: int
    cost: float
    keypoint_errors: np.ndarray
    pinned: np.ndarray
    targets: np.ndarray
    solve_time: float

    @property
    def joints(self) -> np.ndarray:
        """(20,) rad."""
        return self.state[6:]


@dataclass(frozen=True)
class Op3Trajectory:
    """A retargeted clip.

    Attributes:
        states: (F, 26). iterations: (F,). costs: (F,). keypoint_errors: (F, K) m.
        contacts: (F, 4) bool labels. pinned: (F, 4) bool. targets: (F, K, 3) m.
        solve_times: (F,) s. scale: the uniform scale. fps: frames per second. solver: its name.
    """

    states: np.ndarray
    iterations: np.ndarray
    costs: np.ndarray
    keypoint_errors: np.ndarray
    contacts: np.ndarray
    pinned: np.ndarray
    targets: np.ndarray
    solve_times: np.ndarray
    scale: float
    fps: float
    solver: str

    @property
    def joints(self) -> np.ndarray:
        """(F, 20) rad, JOINT_NAMES order."""
        return self.states[:, 6:]
