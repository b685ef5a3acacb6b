"""Clip metrics against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from artimo.sim.recording.clip_metrics import ClipSeries, MetricsConfig, clip_metrics, fall_frame, sole_corner_skating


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
