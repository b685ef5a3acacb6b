"""Gait statistics against hand-built clips with known speed, cadence, arm swing and lean (issue 22)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from artimo.policy.evaluation.gait_stats import GaitJoints, GaitStats, gait_stats, z_scores
from artimo.policy.evaluation.motion_quality import QualityError

FPS = 30.0
J = GaitJoints(root=0, head=1, left_hand=2, right_hand=3, left_foot=4, right_foot=5, left_hip=6, right_hip=7,
               left_shoulder=8, right_shoulder=9)


def _clip(seconds: float = 4.0, speed: float = 1.0, step_hz: float = 1.0, swing: float = 0.2, lean_fwd: float = 0.1):
    """Walking along +z (left at +x): each foot plants for 60 % of its 1/step_hz cycle, the hands swing
    fore and aft by +-swing, the head sits lean_fwd ahead of the root, 0.6 m above it."""
    t = np.arange(round(seconds * FPS) + 1) / FPS
    z = speed * t
    p = np.zeros((len(t), 10, 3))
    p[:, 0] = np.stack([np.zeros_like(t), np.full_like(t, 0.9), z], 1)
    p[:, 1] = p[:, 0] + [0.0, 0.6, lean_fwd]
    for k, (x, ph) in enumerate(((0.25, 0.0), (-0.25, 0.5))):
        p[:, 2 + k] = np.stack([np.full_like(t, x), np.full_like(t, 1.0), z + swing * np.sin(2 * np.pi * (t + ph))], 1)
    for k, (x, off) in enumerate(((0.1, 0.0), (-0.1, 0.5))):
        phase = np.mod(step_hz * t + off, 1.0)
        stance = phase < 0.6
        plant = speed * (t - phase / step_hz)  # where the foot came down
        p[:, 4 + k] = np.stack([np.full_like(t, x), np.where(stance, 0.0, 0.1), np.where(stance, plant, z)], 1)
    for k, (x, y) in enumerate(((0.1, 0.9), (-0.1, 0.9), (0.2, 1.4), (-0.2, 1.4))):
        p[:, 6 + k] = np.stack([np.full_like(t, x), np.full_like(t, y), z], 1)
    return p


def test_the_five_statistics_of_a_known_walk():
    s = gait_stats(_clip(), J, FPS)
    assert s.speed_m_s == pytest.approx(1.0, rel=1e-9)
    assert s.cadence_steps_min == pytest.approx(120.0)  # two feet, one step each per second
    assert s.stride_m == pytest.approx(1.0)  # 2 x 1 m/s / 2 steps/s
    t = np.arange(121) / FPS
    lo, hi = np.percentile(0.2 * np.sin(2 * np.pi * t), [5, 95])
    assert s.arm_swing_m == pytest.approx(hi - lo, rel=1e-9)
    assert s.trunk_lean_deg == pytest.approx(math.degrees(math.atan2(0.1, 0.6)))


def test_slower_steps_and_a_backward_lean_are_told_apart():
    s = gait_stats(_clip(speed=0.8, step_hz=0.8, lean_fwd=-0.05), J, FPS)
    assert s.cadence_steps_min == pytest.approx(96.0, rel=0.02)
    assert s.trunk_lean_deg < 0 and s.speed_m_s == pytest.approx(0.8)


def test_a_short_clip_where_one_foot_begins_one_contact_keeps_the_cadence():
    # 0.2-1.8 s: the left foot comes down at 1 s only, the right at 0.5 and 1.5 s: pooled, three contacts
    # in 1 s are two steps a second (counting each foot's own rate would give the left 0 and 60 in all)
    s = gait_stats(_clip(seconds=2.0)[6:55], J, FPS)
    assert s.cadence_steps_min == pytest.approx(120.0)
    assert s.stride_m == pytest.approx(1.0)


def test_z_scores_and_errors():
    ref = [GaitStats(1.0, 120, 1.0, 0.3, 5.0), GaitStats(1.2, 130, 1.1, 0.3, 7.0)]
    z = z_scores(GaitStats(1.1, 140, 1.0, 0.3, 3.0), ref)
    assert z["speed_m_s"] == pytest.approx(0.0) and z["trunk_lean_deg"] == pytest.approx(-3.0 / math.sqrt(2), abs=1e-3)
    assert z["arm_swing_m"] is None  # no spread in the reference
    near = [GaitStats(1.0, 120, 1.0, 0.3, 5.0), GaitStats(1.2, 130, 1.1, 0.3 + 1e-15, 7.0)]
    assert z_scores(GaitStats(1.1, 140, 1.0, 0.31, 3.0), near)["arm_swing_m"] is None  # a rounding-sized spread
    with pytest.raises(QualityError, match="at least two"):
        z_scores(ref[0], ref[:1])
    bad = _clip()
    bad[3, 0, 0] = np.nan
    with pytest.raises(QualityError, match="NaN"):
        gait_stats(bad, J, FPS)
