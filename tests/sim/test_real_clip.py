"""One real Bandai walk: tracked with the assist it stays up with a few centimetres of error and
little penetration; PD alone (strict) falls and the fall is reported."""

from __future__ import annotations

import numpy as np
import pytest

from artimo.motion import read_bvh
from artimo.sim.humanoid.reference import sole_points
from artimo.sim.recording.recorder import RecordConfig, record_clip, simulate_clip
from artimo.sim.tracking.config import TrackConfig
from artimo.sim.tracking.presets import RECORD_TRACK


def _walk(bandai_files):
    path = next(p for p in bandai_files if p.name == "dataset-2_walk_normal_001.bvh")
    return read_bvh(path).slice(0, 121)  # 4 s


def _metrics_of(bandai_files, configs, names=("walk_normal_001", "walk_feminine_002", "run_normal_001")):
    """Per config, the metrics of the first 4 s of each named take (one list per config)."""
    out = [[] for _ in configs]
    for name in names:
        clip = read_bvh(next(p for p in bandai_files if p.name == f"dataset-2_{name}.bvh")).slice(0, 121)
        for ms, cfg in zip(out, configs, strict=True):
            ms.append(simulate_clip(clip, cfg).metrics)
    return out


def _corner_sum(ms) -> float:
    """The sole corners' slide (the diagnostic the settings below were chosen on) summed over clips, mm/frame."""
    return sum(m["sole_corner_skating_simulation_mm"] for m in ms)


def _assert_each_skates_less(new, old) -> None:
    """Every clip of ``new`` skates less than its ``old`` twin, tracks no worse (5 mm) and stays shallow."""
    for a, b in zip(new, old, strict=True):
        assert a["sole_corner_skating_simulation_mm"] < b["sole_corner_skating_simulation_mm"]
        assert a["mpjpe_global_mm"] < b["mpjpe_global_mm"] + 5.0
        assert a["penetration_mean_mm"] < 5.0


def _as_measured(cfg: RecordConfig) -> RecordConfig:
    """``cfg`` on the tracking that the soles' and legs' settings were chosen under: MuJoCo's own contact
    rows (no velocity product) and its implicit damping outside the contact solve. With both fixes the
    creep those settings cut is mostly gone (the light, uncapped legs slide 0.37 against 0.33 mm/frame on
    ``_walk``'s loaded soles, the 8 ms friction skates 2.78 against 2.79), so they are compared there."""
    import dataclasses

    return dataclasses.replace(cfg, track=dataclasses.replace(cfg.track, contact_velocity_product=False,
                                                              solver_damping=False))


@pytest.mark.data
def test_real_walk_tracks_with_assist(bandai_files, tmp_path) -> None:
    m = record_clip(_walk(bandai_files), tmp_path / "walk", RecordConfig(video=False))
    assert not m["fall"]
    assert 10 < m["mpjpe_global_mm"] < 80
    assert m["sole_corner_skating_reference_mm"] > 0.5  # the mocap feet slide a little
    # measured 0.59 vs 1.82 mm/frame on these 4 s (0.68 with the friction on the contacts' time constant,
    # 0.79 with the softer contacts before, 1.04 with the earlier gains, lead and cap, 1.6
    # before the damping cap and the heavier legs, 3.6 before the target lead and the fitted soles, 6.1
    # before the root went through the floor)
    assert m["sole_corner_skating_simulation_mm"] < 0.5 * m["sole_corner_skating_reference_mm"]
    assert m["penetration_mean_mm"] < 5
    assert m["assist_force_p95_bw"] <= RECORD_TRACK.assist.max_force + 1e-9  # the recording cap, 0.15 bw
    # reported (its speed is measured by benchmarks/record.py, "real_time_factor" per clip, beside the
    # machine's load: a speed asserted here fails on a busy machine)
    assert np.isfinite(m["real_time_factor"]) and m["real_time_factor"] > 0


@pytest.mark.data
def test_real_walk_strict_mode_falls_and_reports_it(bandai_files, tmp_path) -> None:
    cfg = RecordConfig(video=False, track=TrackConfig(strict=True))
    m = record_clip(_walk(bandai_files), tmp_path / "strict", cfg)
    assert m["fall"] and m["strict"]
    assert 0 < m["fall_time_s"] < 4.0
    assert m["assist_force_mean_bw"] == 0.0
    assert (tmp_path / "strict" / "filtered.bvh").exists()  # the clip is kept


def _loaded_slide_mm(clip) -> float:
    """Mean horizontal motion (mm/frame) of the corners of sole boxes that carry over half the body
    weight in two consecutive frames and lie within 5 mm of the floor (planted, loaded soles)."""
    import numpy as np

    from artimo.sim.humanoid.reference import body_summary

    _, soles, _ = body_summary(clip.humanoid, clip.result.qpos)  # (F, G, 4, 3)
    z = soles[..., 2]
    loaded = clip.result.contact_force > 0.5 * clip.humanoid.weight  # (F, G)
    pair = (loaded[:-1] & loaded[1:])[..., None] & (z[:-1] < 0.005) & (z[1:] < 0.005)
    disp = np.linalg.norm(soles[1:, ..., :2] - soles[:-1, ..., :2], axis=-1)
    return float(1e3 * disp[pair].mean())


@pytest.mark.data
def test_real_walk_through_the_floor_plants_the_soles_with_less_assist(bandai_files) -> None:
    """The recorded tracking (root through the floor) against the previous one (balance wrench through
    the legs plus the assist's own PD), same 4 s walk: loaded soles slide less, the assist is smaller."""
    import dataclasses

    from artimo.sim.humanoid.model import HumanoidConfig
    from artimo.sim.recording.recorder import simulate_clip
    from artimo.sim.tracking.presets import RECORD_TRACK

    walk = _walk(bandai_files)
    new = simulate_clip(walk, RecordConfig(video=False))
    old = simulate_clip(walk, RecordConfig(video=False, humanoid=HumanoidConfig(),
                                           track=dataclasses.replace(RECORD_TRACK, contact_forces=False)))
    assert RECORD_TRACK.contact_forces
    assert not new.metrics["fall"] and not old.metrics["fall"]
    # measured: loaded soles 0.61 vs 3.26 mm/frame, skating 0.79 vs 4.65 mm/frame, assist 0.041 vs 0.103
    # bw, MPJPE 14 vs 43 mm
    slide_new, slide_old = _loaded_slide_mm(new), _loaded_slide_mm(old)
    assert slide_new < 0.7 * slide_old, (slide_new, slide_old)
    assert new.metrics["sole_corner_skating_simulation_mm"] < 0.8 * old.metrics["sole_corner_skating_simulation_mm"]
    assert new.metrics["assist_force_mean_bw"] < 0.75 * old.metrics["assist_force_mean_bw"]
    assert new.metrics["mpjpe_global_mm"] < 65


@pytest.mark.data
def test_real_walk_capped_damping_and_heavier_legs_keep_loaded_soles_still(bandai_files) -> None:
    """MuJoCo's implicit actuator damping against light leg hinges lets planted soles slide: the recorded
    humanoid (damping at most critical, leg armature 0.06) against the same without (same tracking)."""
    import dataclasses

    walk = _walk(bandai_files)
    cfg = _as_measured(RecordConfig(video=False))
    assert cfg.humanoid.damping_ratio_cap is not None and cfg.humanoid.leg_armature is not None
    light = dataclasses.replace(cfg.humanoid, leg_armature=None, damping_ratio_cap=None)
    new = simulate_clip(walk, cfg)
    old = simulate_clip(walk, dataclasses.replace(cfg, humanoid=light))
    assert not new.metrics["fall"] and not old.metrics["fall"]
    # measured: loaded soles 0.38 vs 0.43 mm/frame, skating 0.62 vs 0.78 mm/frame, MPJPE 13 vs 54 mm with de
    # Leva's segment masses (0.40 vs 0.50, 0.61 vs 0.90, 14 vs 56 with the geometry's; 0.61 vs 1.08, 0.79 vs
    # 1.87 and 14 vs 67 at earlier stops' ankles and corner-force margin)
    slide_new, slide_old = _loaded_slide_mm(new), _loaded_slide_mm(old)
    assert slide_new < 0.9 * slide_old, (slide_new, slide_old)
    assert new.metrics["sole_corner_skating_simulation_mm"] < 0.9 * old.metrics["sole_corner_skating_simulation_mm"]
    assert new.metrics["mpjpe_global_mm"] < old.metrics["mpjpe_global_mm"] + 5.0


@pytest.mark.data
def test_real_run_stiffer_legs_track_closer_with_less_assist(bandai_files) -> None:
    """Mocap clips record with hips and knees at 800 N m/rad, damping 0.08 s x kp and a 15 ms lead
    (MOCAP_HUMANOID, RECORD_TRACK); against 500 N m/rad, 0.06 s and 33 ms (an earlier stop's), with the
    same 0.15 bw cap, on a 4 s run the stiffer legs trail less: closer tracking, less assist, less
    skating (the assist no more)."""
    import dataclasses

    from artimo.sim.humanoid.gains import GainConfig

    path = next(p for p in bandai_files if p.name == "dataset-2_run_normal_001.bvh")
    run = read_bvh(path).slice(0, 121)
    cfg = RecordConfig(video=False)
    assert cfg.humanoid.gains.kp_leg == 800.0 and cfg.track.assist.max_force == 0.15
    before = dataclasses.replace(
        cfg, humanoid=dataclasses.replace(cfg.humanoid, gains=GainConfig(kv_ratio=0.06, kp_toe=50.0)),
        track=dataclasses.replace(cfg.track, target_lead=0.033,
                                  assist=dataclasses.replace(cfg.track.assist, max_force=0.15)))
    new, old = simulate_clip(run, cfg).metrics, simulate_clip(run, before).metrics
    assert not new["fall"] and not old["fall"]
    # measured: MPJPE 38 vs 51 mm, assist 0.115 vs 0.118 bw, skating 0.93 vs 1.08 mm/frame (reference 2.76)
    # with de Leva's segment masses (41 vs 53, 0.117 vs 0.121, 1.14 vs 1.41 with the geometry's; 44 vs 61 mm,
    # 0.123 vs 0.126 bw, 1.21 vs 2.21 mm/frame at an earlier stop);
    # at the 0.13 bw cap of the time (and the soles clipped to the first frame) the new legs also took
    # less assist: 0.109 vs 0.131 bw
    assert new["mpjpe_global_mm"] < 0.8 * old["mpjpe_global_mm"]
    assert new["assist_force_mean_bw"] < old["assist_force_mean_bw"]
    assert new["sole_corner_skating_simulation_mm"] < 0.9 * old["sole_corner_skating_simulation_mm"]
    assert new["sole_corner_skating_simulation_mm"] < new["sole_corner_skating_reference_mm"]


def _toe_errors(clip) -> np.ndarray:
    """Per frame before any fall, the largest |simulated - reference| toe hinge angle, rad."""
    frames, cols = clip.metrics["metric_frames"], clip.humanoid.toe_qpos
    return np.abs(clip.result.qpos[:frames, cols] - clip.reference.qpos[:frames, cols]).max(axis=1)


def _toe_error(clip) -> float:
    return float(_toe_errors(clip).max())


def _toe_share(clip) -> float:
    """Share of the frames with a toe hinge more than 0.5 rad from the reference."""
    return float(np.mean(_toe_errors(clip) > 0.5))


@pytest.mark.data
def test_real_walks_toes_hold_the_push_off(bandai_files) -> None:
    """Recorded clips give the toes 150 N m/rad (RECORD_HUMANOID): at 50 (the gains of docs/references.md) their
    30 N m limit is less than a push-off puts on them, and the loaded toe folds under the foot (four 4 s takes)."""
    import dataclasses

    cfg = RecordConfig(video=False)
    assert cfg.humanoid.gains.kp_toe == 150.0
    weak = dataclasses.replace(cfg, humanoid=dataclasses.replace(
        cfg.humanoid, gains=dataclasses.replace(cfg.humanoid.gains, kp_toe=50.0)))
    new, old = [], []
    for name in ("walk_masculine_018", "walk_exhausted_009", "walk_youthful_027", "walk-turn-left_exhausted_007"):
        path = next(p for p in bandai_files if p.name == f"dataset-2_{name}.bvh")
        walk = read_bvh(path).slice(0, 121)
        a, b = simulate_clip(walk, cfg), simulate_clip(walk, weak)
        assert not a.metrics["fall"] and not b.metrics["fall"]
        new.append(a)
        old.append(b)
    # measured: share of frames with a toe more than 0.5 rad off 0.01/0.00/0.00/0.00 against
    # 0.20/0.17/0.14/0.08; largest toe error 0.53 rad against 1.99 (with the soles clipped to the first
    # frame's tilt: 0.06/0.02/0.00/0.03 against 0.36/0.32/0.17/0.44, 1.83 against 2.76 rad)
    assert np.mean([_toe_share(c) for c in new]) < 0.03 and np.mean([_toe_share(c) for c in old]) > 0.1
    assert max(_toe_error(c) for c in new) < 1.0 < max(_toe_error(c) for c in old)


@pytest.mark.data
def test_real_stiffer_sole_contacts_slide_less(bandai_files) -> None:
    """Mocap clips record on sole contacts of (0.01 s, 1.5) (MOCAP_HUMANOID): against the last stop's
    (0.015 s, 1) the loaded soles slide less, with the same tracking, on two walks and a run (4 s each)."""
    import dataclasses

    cfg = _as_measured(RecordConfig(video=False))
    assert cfg.humanoid.sole_solref == (0.01, 1.5)
    # the contacts alone: friction on the contacts' own time constant on both sides
    cfg = dataclasses.replace(cfg, humanoid=dataclasses.replace(cfg.humanoid, sole_friction_solref=None))
    soft = dataclasses.replace(cfg, humanoid=dataclasses.replace(cfg.humanoid, sole_solref=(0.015, 1.0)))
    new, old = _metrics_of(bandai_files, (cfg, soft))
    assert not any(m["fall"] for m in new + old)
    # measured: skating 0.67/1.31/1.57 against 0.81/1.50/2.71 mm/frame, MPJPE 14/18/41 mm either way (at
    # the last stop's ankles and corner-force margin: 0.68/1.55/2.02 against 0.79/1.85/3.35)
    assert _corner_sum(new) < 0.85 * _corner_sum(old)
    _assert_each_skates_less(new, old)


@pytest.mark.data
def test_real_firm_sole_friction_slides_less(bandai_files) -> None:
    """Mocap clips record with the soles' friction on its own 8 ms time constant (MOCAP_HUMANOID's
    ``sole_friction_solref``): against the contacts' 10 ms the soles skate less on two walks and a run
    (4 s each), with the same tracking error and depth."""
    import dataclasses

    cfg = _as_measured(RecordConfig(video=False))
    assert cfg.humanoid.sole_friction_solref == (0.008, 1.0) and cfg.humanoid.elliptic_cone
    same = dataclasses.replace(cfg, humanoid=dataclasses.replace(cfg.humanoid, sole_friction_solref=None))
    new, old = _metrics_of(bandai_files, (cfg, same))
    assert not any(m["fall"] for m in new + old)
    # measured: skating 0.61/1.24/1.21 against 0.67/1.31/1.57 mm/frame (at the last stop's ankles and
    # corner-force margin: 0.59/1.43/1.62 against 0.68/1.55/2.02)
    assert _corner_sum(new) < 0.9 * _corner_sum(old)
    _assert_each_skates_less(new, old)


@pytest.mark.data
def test_real_runs_starting_mid_swing_plant_flat_soles(bandai_files) -> None:
    """Two toe runs whose first frame has the left foot in the air, pitched 146 degrees from how it
    plants: the fitted soles follow the planted frames (SoleFitConfig.max_tilt None) and the runs stand;
    with the old 0.5 rad clip towards the first frame the left toe box stayed 34 mm above the floor when
    planted and both fell about 1.1 s in."""
    import dataclasses

    from artimo.sim.humanoid.soles import SoleFitConfig

    cfg = RecordConfig(video=False)
    assert cfg.sole_fit.max_tilt is None
    clipped = dataclasses.replace(cfg, sole_fit=SoleFitConfig(max_tilt=0.5))
    for name in ("run_active_002", "run_active_018"):
        run = read_bvh(next(p for p in bandai_files if p.name == f"dataset-2_{name}.bvh"))
        new, old = simulate_clip(run, cfg), simulate_clip(run, clipped)
        assert not new.metrics["fall"], name
        assert old.metrics["fall"] and old.metrics["fall_time_s"] < 1.5, name
        # planted soles meet the floor: the lowest sole corner of each stance frame of the reference
        ref_low = sole_points(new.humanoid, new.reference.qpos)[..., 2].min(axis=(1, 2))
        old_low = sole_points(old.humanoid, old.reference.qpos)[..., 2].min(axis=(1, 2))
        assert ref_low.max() > 0.1  # flight phases
        # the left stance, frames 13-15: measured 0 mm against 34 mm on both runs
        assert ref_low[13:16].max() < 0.005 and old_low[13:16].min() > 0.025
        assert new.metrics["mpjpe_global_mm"] < 60  # measured 42 and 53 mm


@pytest.mark.data
def test_real_velocity_product_keeps_planted_soles_still(bandai_files) -> None:
    """Recorded clips put the contact points' velocity-product acceleration into MuJoCo's contact rows
    (RECORD_TRACK.contact_velocity_product): on three runs and a walk (4 s each) the soles skate less than
    without it, with no fall and no worse tracking."""
    import dataclasses

    cfg = RecordConfig(video=False)
    assert cfg.track.contact_velocity_product
    without = dataclasses.replace(cfg, track=dataclasses.replace(cfg.track, contact_velocity_product=False))
    names = ("run_normal_001", "run_active_001", "run_feminine_005", "walk_normal_001")
    new, old = _metrics_of(bandai_files, (cfg, without), names)
    assert not any(m["fall"] for m in new + old)
    # measured: skating 1.24/1.27/1.32 (walk 0.56) against 1.21/2.14/1.88 (0.59) mm/frame, MPJPE within 1 mm,
    # penetration 2.5/1.5/2.0 against 1.5/0.8/1.2 mm (the normal rows take their velocity product too)
    assert _corner_sum(new[:3]) < 0.85 * _corner_sum(old[:3])
    for a, b in zip(new, old, strict=True):
        assert a["mpjpe_global_mm"] < b["mpjpe_global_mm"] + 5.0
        assert a["penetration_mean_mm"] < 5.0


@pytest.mark.data
def test_real_solver_damping_keeps_planted_soles_still(bandai_files) -> None:
    """Mocap clips put the hinges' damping where the contact solver sees it (MOCAP_TRACK.solver_damping): on
    three walks and a run (4 s each) every clip's soles skate less than with MuJoCo's implicit damping, with
    no fall and no worse tracking, on the body it was chosen on: the geometry's masses. With de Leva's
    segment masses (the default) it helps three of the four: skating 0.52/1.03/0.93/1.68 against
    0.57/1.07/1.08/1.42 mm/frame, MPJPE 14/18/38/62 against 13/18/39/58 mm (docs/tuning.md#segment-masses)."""
    import dataclasses

    cfg = RecordConfig(video=False)
    cfg = dataclasses.replace(cfg, humanoid=dataclasses.replace(cfg.humanoid, anthropometry=None))
    assert cfg.track.solver_damping and cfg.track.contact.friction_margin == 0.4
    without = dataclasses.replace(cfg, track=dataclasses.replace(cfg.track, solver_damping=False))
    names = ("walk_normal_001", "walk_feminine_002", "run_normal_001", "walk-turn-left_normal_002")
    new, old = _metrics_of(bandai_files, (cfg, without), names)
    assert not any(m["fall"] for m in new + old)
    # measured: skating 0.56/1.08/1.14/2.01 against 0.59/1.10/1.19/2.13 mm/frame, MPJPE 14/19/41/57 against
    # 14/18/42/69 mm (the slip the solver did not plan is a few mm/s: tests/sim/test_solver_damping.py)
    _assert_each_skates_less(new, old)
    assert _corner_sum(new) < 0.97 * _corner_sum(old)


@pytest.mark.data
def test_real_cmu_walk_records_by_its_profile(cmu_dir) -> None:
    """The shared CMU walk (31 joints, 120 fps, ZYX/ZXY channels) in file units and in metres, whole (10.4 s):
    read as ``cmu``, built from de Leva's segments with its six never-turned zero-offset joints welded
    (72 hinges, not 90), tracked without a fall, MPJPE under 60 mm and the file measure's skating under twice the
    capture's (issue #21; its goal of half is not met: docs/tuning.md#cmu-rigid-joints)."""
    for name in ("131_02.bvh", "scaled_131_02.bvh"):
        clip = simulate_clip(read_bvh(cmu_dir / name), RecordConfig(video=False))
        m = clip.metrics
        assert clip.profile is not None and clip.profile.name == "cmu"
        assert m["body_height_m"] == pytest.approx(1.70, abs=0.01)
        assert m["body_stature_m"] == pytest.approx(1.41, abs=0.01)
        assert m["hinges"] == 72
        # measured: MPJPE 29 mm on both files, assist 0.06 bw, skating 1.46 -> 2.41 mm/frame (1.65x).
        # With hinges on the still joints: MPJPE 53 / 46 mm, assist 0.10 bw, 1.46 -> 5.85 / 5.66 (4.0x /
        # 3.9x); before the profile and the table (read as 100style): MPJPE 34 / 49 mm
        assert not m["fall"] and m["mpjpe_global_mm"] < 40.0, (name, m["mpjpe_global_mm"])
        assert m["skating_ratio_filtered_over_reference"] < 2.0, (name, m["skating_ratio_filtered_over_reference"])
