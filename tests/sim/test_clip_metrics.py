"""Clip metrics against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from artimo.sim.recording.clip_metrics import (
    ClipSeries,
    MetricsConfig,
    clip_metrics,
    fall_frame,
    sole_corner_skating,
    standing_frames,
)


def test_sole_corner_skating_counts_only_contact_pairs() -> None:
    F = 5
    pts = np.zeros((F, 2, 3))
    pts[:, 0, 0] = np.arange(F) * 0.004  # point 0 on the ground, sliding 4 mm/frame
    pts[:, 1, 2] = 0.05  # point 1 in the air, moving fast
    pts[:, 1, 0] = np.arange(F) * 0.1
    out = sole_corner_skating(pts, contact_height=0.005, threshold=0.0025)
    assert out["contact_pairs"] == F - 1
    assert out["skating_mm"] == pytest.approx(4.0)
    assert out["skating_share"] == 1.0
    pts[2, 0, 2] = 0.01  # lifted in frame 2: the pairs (1,2) and (2,3) drop out
    out = sole_corner_skating(pts)
    assert out["contact_pairs"] == F - 3


def test_fall_frame_by_head_height_or_body_error() -> None:
    head = np.array([1.6, 1.6, 1.0, 0.7, 0.5])
    ref = np.full(5, 1.6)
    err = np.zeros(5)
    assert fall_frame(head, ref, err) == 3
    err[1] = 0.6
    assert fall_frame(head, ref, err) == 1
    assert fall_frame(ref, ref, np.zeros(5)) is None


def test_clip_metrics_numbers() -> None:
    F, J = 10, 3
    rng = np.random.default_rng(0)
    ref = rng.normal(size=(F, J, 3)) + [0, 0, 1.0]
    ref[:, 2, 2] = 1.6  # the head
    sim = ref + [0.01, 0.0, 0.0]  # 10 mm everywhere, same shape
    feet = np.zeros((F, 4, 3))
    lowest = np.full(F, -0.002)
    assist = np.zeros((F, 6))
    assist[:, 2] = 0.1 * 700.0
    m = clip_metrics(ClipSeries(fps=30.0, sim_joints=sim, ref_joints=ref, root_index=0, head_index=2, sim_feet=feet,
                                ref_feet=feet, sim_lowest=lowest, sim_qpos=np.zeros((F, 10)), assist=assist,
                                weight=700.0, max_force=0.3 * 700, max_torque=50.0, saturated=np.zeros(F),
                                wall_time=0.1, sim_time=1.0),
                     MetricsConfig())
    assert m["mpjpe_global_mm"] == pytest.approx(10.0)
    assert m["mpjpe_local_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["root_drift_final_mm"] == pytest.approx(10.0)
    assert m["penetration_mean_mm"] == pytest.approx(2.0)
    assert m["assist_force_mean_bw"] == pytest.approx(0.1)
    assert m["assist_at_cap_share"] == 0.0
    assert m["real_time_factor"] == pytest.approx(10.0)
    assert not m["fall"] and m["survival"] == 1.0


def test_metrics_after_a_fall_cover_the_frames_before_it() -> None:
    F, J = 20, 3
    ref = np.zeros((F, J, 3))
    ref[:, 2, 2] = 1.6
    sim = ref.copy()
    sim[10:, :, 2] = 0.1  # on the floor from frame 10: head at 0.1 m
    kw = {
        "fps": 30.0,
        "root_index": 0,
        "head_index": 2,
        "sim_feet": np.zeros((F, 4, 3)),
        "ref_feet": np.zeros((F, 4, 3)),
        "sim_lowest": np.zeros(F),
        "sim_qpos": np.zeros((F, 10)),
        "assist": np.zeros((F, 6)),
        "weight": 700.0,
        "max_force": 210.0,
        "max_torque": 50.0,
        "saturated": np.zeros(F),
        "wall_time": 1.0,
        "sim_time": 1.0,
    }
    m = clip_metrics(ClipSeries(sim_joints=sim, ref_joints=ref, **kw))
    assert m["fall"] and m["fall_frame"] == 10 and m["metric_frames"] == 10
    assert m["mpjpe_global_mm"] == pytest.approx(0.0)  # the frames before the fall tracked exactly
    assert m["survival"] == pytest.approx(0.5)
    m = clip_metrics(ClipSeries(sim_joints=ref, ref_joints=ref, diverged_frame=4, **kw))
    assert m["fall"] and m["fall_frame"] == 4 and m["metric_frames"] == 4
    # the overdrive share covers the frames before the fall too: 0.5 of the hinges over their limit there,
    # all of them on the floor afterwards
    over = np.where(np.arange(F) < 10, 0.5, 1.0)
    assert (
        clip_metrics(ClipSeries(sim_joints=sim, ref_joints=ref, overdriven=over, **kw))["actuator_overdrive_share"]
        == 0.5
    )
    assert clip_metrics(ClipSeries(sim_joints=sim, ref_joints=ref, **kw))["actuator_overdrive_share"] is None


def test_standing_frames_need_a_still_root_for_a_second() -> None:
    fps = 30.0
    root = np.zeros((120, 3))
    root[:, 0] = np.r_[np.zeros(40), np.arange(1, 41) * 0.03, np.full(40, 1.2)]  # still, walk 0.9 m/s, still
    root[100:, 0] += 0.001 * np.arange(20)  # a 3 cm/s creep: still below 0.05 m/s
    still = standing_frames(root, fps)
    assert still[:35].all() and not still[45:75].any() and still[85:].all()
    short = np.zeros((120, 3))
    short[20:, 0] = np.arange(100) * 0.03  # 20 frames still (0.67 s): too short
    assert not standing_frames(short, fps)[:15].any()
    assert standing_frames(short, fps, MetricsConfig(still_min_s=0.5))[:15].all()


def test_standing_metrics_are_the_assist_and_root_speed_while_the_reference_stands() -> None:
    F, J = 70, 3
    ref = np.zeros((F, J, 3))
    ref[:, 2, 2] = 1.6
    ref[40:, :, 0] += 0.03 * np.arange(1, 31)[:, None]  # stands 1.3 s, then walks at 0.9 m/s
    sim = ref.copy()
    sim[:40, :, 1] += 0.002 * np.arange(40)[:, None]  # drifts sideways at 0.06 m/s while the reference stands
    assist = np.zeros((F, 6))
    assist[:40, 0] = 0.02 * 700.0
    assist[40:, 0] = 0.2 * 700.0
    m = clip_metrics(ClipSeries(fps=30.0, sim_joints=sim, ref_joints=ref, root_index=0, head_index=2,
                                sim_feet=np.zeros((F, 4, 3)), ref_feet=np.zeros((F, 4, 3)), sim_lowest=np.zeros(F),
                                sim_qpos=np.zeros((F, 10)), assist=assist, weight=700.0, max_force=210.0,
                                max_torque=50.0, saturated=np.zeros(F), wall_time=1.0, sim_time=1.0))
    n = m["standing_frames"]
    assert 37 <= n <= 40  # the moving-average window eats the frames next to the first step
    assert m["standing_assist_mean_bw"] == pytest.approx(0.02)
    assert m["standing_root_speed_m_s"] == pytest.approx(0.06)
