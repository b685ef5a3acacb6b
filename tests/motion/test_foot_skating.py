"""The weighted foot skating (motion.foot_skating) against hand computations on tiny motions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from artimo.errors import ArtimoError
from artimo.motion import Motion, SkatingConfig, Skeleton, foot_skating_mm, motion_foot_skating, skating_weight

H = 0.025


def _foot_motion(xz: np.ndarray, y: np.ndarray, fps: float = 30.0) -> Motion:
    """A root with a child foot 0.1 m in front; the root carries the path ``xz (F, 2)`` at heights ``y``."""
    sk = Skeleton(("Root", "Foot"), (-1, 0), np.array([[0.0, 0, 0], [0, 0, 0.1]]),
                  (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"), ()))
    F = len(y)
    rot = np.zeros((F, 2, 4))
    rot[..., 0] = 1.0
    tr = np.zeros((F, 2, 3))
    tr[:, 0, 0], tr[:, 0, 1], tr[:, 0, 2] = xz[:, 0], y, xz[:, 1]
    tr[:, 1] = [0.0, 0.0, 0.1]
    return Motion(sk, rot, tr, fps)


def test_weight_at_the_floor_half_height_and_above() -> None:
    w = skating_weight(np.array([0.0, H / 2, H, 2 * H, -0.01]), H)
    assert w[0] == pytest.approx(1.0)
    assert w[1] == pytest.approx(2.0 - math.sqrt(2.0))
    assert w[2] == pytest.approx(0.0)
    assert w[3] == 0.0
    assert w[4] == pytest.approx(1.0)  # below the floor counts as on it


def test_sliding_foot_at_known_speed_and_heights() -> None:
    # 2 cm per frame along x (0.6 m/s at 30 fps); the floor (5th percentile of 41 frames) is the 10 frames at 0
    F = 41
    y = np.zeros(F)
    y[10:20] = H / 2
    y[20:30] = 0.1  # lifted: adds 0
    y[30:] = 0.0
    xz = np.stack([0.02 * np.arange(F), np.zeros(F)], axis=1)
    # by hand, pair (t, t+1) with mean height m: 20 mm x (2 - 2^(m/H)) if m < H
    expect = []
    for t in range(F - 1):
        m = 0.5 * (y[t] + y[t + 1])
        expect.append(20.0 * (2 - 2 ** (m / H)) if m < H else 0.0)
    got = motion_foot_skating(_foot_motion(xz, y), ["Foot"])
    assert got["Foot"] == pytest.approx(np.mean(expect))
    assert got["overall"] == pytest.approx(np.mean(expect))
    # the parts: 19 pairs on the floor (0-9 and 30-40), 9 at H/2, the transitions 9-10 (H/4) and 19-20 (> H)
    by_parts = (19 * 20.0 + 9 * 20.0 * (2 - math.sqrt(2)) + 20.0 * (2 - 2**0.25)) / 40
    assert got["Foot"] == pytest.approx(by_parts)


def test_floor_is_each_joints_own_low_percentile() -> None:
    # the same slide 5 cm higher everywhere (an ankle above its toes) measures the same
    F = 30
    xz = np.stack([np.zeros(F), 0.01 * np.arange(F)], axis=1)
    y = np.zeros(F)
    a = motion_foot_skating(_foot_motion(xz, y), ["Foot"])["Foot"]
    b = motion_foot_skating(_foot_motion(xz, y + 0.05), ["Foot"])["Foot"]
    assert a == pytest.approx(10.0)
    assert b == pytest.approx(a)
    # a joint that stands still does not skate; vertical motion does not count
    still = np.zeros((F, 1, 3))
    still[:, 0, 1] = np.linspace(0, 0.01, F)
    assert foot_skating_mm(still)[0] == 0.0


def test_height_threshold_is_configurable_and_errors_name_the_joint() -> None:
    F = 10
    xz = np.stack([0.01 * np.arange(F), np.zeros(F)], axis=1)
    y = np.full(F, 0.03)
    y[0] = 0.0  # floor (5th percentile) ~ 0.0135 over 10 frames: heights 1.5 cm above it
    floor = np.percentile(y, 5)
    m = _foot_motion(xz, y)
    w_small = motion_foot_skating(m, ["Foot"], SkatingConfig(contact_height=0.01))["Foot"]
    w_big = motion_foot_skating(m, ["Foot"], SkatingConfig(contact_height=0.1))["Foot"]
    hand = np.mean([10.0 * (2 - 2 ** ((0.5 * (y[t] + y[t + 1]) - floor) / 0.1)) for t in range(F - 1)])
    assert w_big == pytest.approx(hand)
    assert w_small < w_big
    with pytest.raises(ArtimoError, match="Toes"):
        motion_foot_skating(m, ["Foot", "Toes"])
    with pytest.raises(ArtimoError, match="F >= 2"):
        foot_skating_mm(np.zeros((1, 2, 3)))
