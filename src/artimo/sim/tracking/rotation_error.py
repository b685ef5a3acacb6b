"""The rotation error between two orientations, as the trackers' PD controllers use it."""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["quat_error"]


def quat_error(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """World-frame rotation vector (3,), rad, of ``q_ref q^-1`` (unit quaternions w, x, y, z, shape (4,)).

    The shorter way round: the product is flipped to a non-negative w before
    :func:`mujoco.mju_quat2Vel` turns it into axis times angle.
    """
    qi = np.empty(4)
    mujoco.mju_negQuat(qi, q)  # the conjugate (w, -x, -y, -z)
    e = np.empty(4)
    mujoco.mju_mulQuat(e, q_ref, qi)
    if e[0] < 0:
        e = -e
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, e, 1.0)
    return v
