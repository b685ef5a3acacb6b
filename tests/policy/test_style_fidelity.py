"""Style fidelity (gait z-scores, pose MMD), style mixing: synthetic styles with known answers, and one
short run of the shipped model on real takes (issue 22)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from artimo.errors import ConfigError
from artimo.policy.evaluation.gait_stats import GAIT_STATS, GaitJoints, GaitStats, gait_stats, z_scores
from artimo.policy.evaluation.motion_quality import QualityError
from artimo.policy.evaluation.pose_mmd import nearest_style, pooled_gamma, pose_features, style_mmd
from artimo.policy.evaluation.style_fidelity import (
    StyleFidelityConfig,
    StyleTake,
    clip_measures,
    controller_generate,
    style_fidelity,
    take_content,
    take_controls,
    travel_headings,
)
from artimo.policy.evaluation.style_mixing import MixingConfig, blend_checks, blends, noise_floor, style_mixing

FPS = 30.0
J = GaitJoints(root=0, head=1, left_hand=2, right_hand=3, left_foot=4, right_foot=5, left_hip=6, right_hip=7,
               left_shoulder=8, right_shoulder=9)
#: (step rate Hz, arm swing m) of two synthetic styles; each take varies the step rate
STYLES = {"slow": (0.8, 0.12), "fast": (1.2, 0.25)}


def _walk(frames: int, step_hz: float, swing: float, stride: float = 1.0, lean: float = 0.1) -> np.ndarray:
    """A walk along +z (left at +x) at ``stride * step_hz`` m/s: each foot plants for 60 % of its cycle,
    the hands swing fore and aft by +-swing at the step rate, the head sits ``lean`` ahead of the root."""
    t = np.arange(frames) / FPS
    speed = stride * step_hz
    z = speed * t
    p = np.zeros((frames, 10, 3))
    p[:, 0] = np.stack([np.zeros_like(t), np.full_like(t, 0.9), z], 1)
    p[:, 1] = p[:, 0] + [0.0, 0.6, lean]
    for k, (x, ph) in enumerate(((0.25, 0.0), (-0.25, 0.5))):
        p[:, 2 + k] = np.stack([np.full_like(t, x), np.full_like(t, 1.0),
                                z + swing * np.sin(2 * np.pi * (step_hz * t + ph))], 1)
    for k, (x, off) in enumerate(((0.1, 0.0), (-0.1, 0.5))):
        phase = np.mod(step_hz * t + off, 1.0)
        stance = phase < 0.6
        plant = speed * (t - phase / step_hz)
        p[:, 4 + k] = np.stack([np.full_like(t, x), np.where(stance, 0.0, 0.1), np.where(stance, plant, z)], 1)
    for k, (x, y) in enumerate(((0.1, 0.9), (-0.1, 0.9), (0.2, 1.4), (-0.2, 1.4))):
        p[:, 6 + k] = np.stack([np.full_like(t, x), np.full_like(t, y), z], 1)
    return p


def _real_takes(seconds: float = 8.0) -> list[StyleTake]:
    """Four takes per style, step rates spread by -0.15..+0.15 Hz around the style's."""
    out = []
    for style, (hz, swing) in STYLES.items():
        for i, d in enumerate((-0.15, -0.05, 0.05, 0.15)):
            out.append(StyleTake(f"synth_walk_{style}_{i:03d}", style, "walk",
                                 _walk(round(seconds * FPS), hz + d, swing)))
    return out


def _fake_model(params: dict[str, tuple[float, float]]):
    """A GenerateFn: the style asked for (the heaviest weight) walks at ``params[style]``."""
    calls = []

    def generate(controls):
        calls.append(controls)
        style = max(controls[0].styles, key=controls[0].styles.get)
        return _walk(len(controls) + 1, *params[style])

    return generate, calls


CFG = StyleFidelityConfig(lead_in_s=1.0, trim_s=0.5, pose_every=2)


def test_z_scores_and_nearest_style_of_synthetic_styles():
    real = _real_takes()
    # "fast" steps at 1.5 Hz instead of 1.2: z of cadence (1.5 - 1.2) / std(1.05, 1.15, 1.25, 1.35) = 2.32
    generate, calls = _fake_model({"slow": (0.8, 0.12), "fast": (1.5, 0.25)})
    out = style_fidelity(real, generate, J, FPS, CFG)
    assert out["styles"] == 2 and len(calls) == len(real)  # one generated clip per real take
    assert [len(c) for c in calls] == [round(CFG.lead_in_s * FPS) + len(t.positions) for t in real]
    sd_hz = float(np.std([-0.15, -0.05, 0.05, 0.15], ddof=1))
    fast, slow = out["generated"]["fast"], out["generated"]["slow"]
    assert fast["z"]["cadence_steps_min"] == pytest.approx(0.3 / sd_hz, abs=0.15)
    assert fast["z"]["speed_m_s"] == pytest.approx(0.3 / sd_hz, abs=0.05)  # stride 1 m: speed = step rate
    assert abs(slow["z"]["cadence_steps_min"]) < 0.1 and abs(slow["z"]["speed_m_s"]) < 0.05
    # the same numbers from gait_stats and z_scores directly, on the same trimmed clips
    w = round(CFG.trim_s * FPS)
    gen = [gait_stats(_walk(len(t.positions), 1.5, 0.25)[w:-w], J, FPS) for t in real if t.style == "fast"]
    ref = [gait_stats(t.positions[w:-w], J, FPS) for t in real if t.style == "fast"]
    mean = GaitStats(*(float(np.mean([getattr(g, k) for g in gen])) for k in GAIT_STATS))
    assert fast["z"] == z_scores(mean, ref)
    assert out["real"]["fast"]["mean"]["cadence_steps_min"] == pytest.approx(1.2 * 120, rel=0.02)
    # pose MMD: both generated styles nearest their own real style
    assert out["own_style_nearest"] == 2 and fast["nearest_by_pose_mmd"] == "fast"
    assert fast["pose_mmd2"]["fast"] < fast["pose_mmd2"]["slow"] and fast["own_rank_by_pose_mmd"] == 1


def test_a_model_that_walks_every_style_alike_is_caught():
    generate, _ = _fake_model({"slow": (0.8, 0.12), "fast": (0.8, 0.12)})  # "fast" is really slow
    out = style_fidelity(_real_takes(), generate, J, FPS, CFG)
    fast = out["generated"]["fast"]
    assert fast["nearest_by_pose_mmd"] == "slow" and fast["nearest_by_gait_z"] == "slow"
    assert out["own_style_nearest"] == 1 and fast["own_rank_by_pose_mmd"] == 2
    assert fast["z"]["cadence_steps_min"] < -3 and fast["max_abs_z"] > 3


def test_the_floor_scores_real_training_takes():
    generate, _ = _fake_model({"slow": (0.8, 0.12), "fast": (1.2, 0.25)})
    train = [StyleTake(f"synth_walk_{s}_1{i}", s, "walk", _walk(200, hz + d, sw))
             for s, (hz, sw) in STYLES.items() for i, d in enumerate((-0.1, 0.1))]
    out = style_fidelity(_real_takes(), generate, J, FPS, CFG, floor_takes=train)
    assert out["floor"]["own_style_nearest"] == 2 and out["floor"]["takes"] == 4


def test_styles_with_too_few_takes_are_left_out_and_none_left_is_an_error():
    real = _real_takes()
    generate, _ = _fake_model(STYLES)
    one_fast = [t for t in real if t.style == "slow"] + [t for t in real if t.style == "fast"][:1]
    out = style_fidelity(one_fast, generate, J, FPS, CFG)
    assert set(out["generated"]) == {"slow"} and set(out["real"]) == {"slow"}
    with pytest.raises(QualityError, match="no style has 2 real takes"):
        style_fidelity(real[:1], generate, J, FPS, CFG)
    with pytest.raises(ConfigError, match="min_takes"):
        StyleFidelityConfig(min_takes=1)


def test_pose_features_are_facing_aligned_and_root_relative():
    p = _walk(40, 1.0, 0.2)
    f = pose_features(p, J)
    assert f.shape == (40, 27)
    # the head sits 0.6 m above and 0.1 m ahead of the root: (x, y, z) = (0, 0.6, 0.1) in the facing frame
    np.testing.assert_allclose(f[:, 0:3], np.tile([0.0, 0.6, 0.1], (40, 1)), atol=1e-12)
    # the same walk turned by 90 deg to the left (facing +x) and moved: the same features
    yaw = math.pi / 2
    rot = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    q = p @ rot.T + [3.0, 0.0, -2.0]
    np.testing.assert_allclose(q[0, 1] - q[0, 0], [0.1, 0.6, 0.0], atol=1e-12)  # ahead is now +x
    np.testing.assert_allclose(pose_features(q, J), f, atol=1e-12)
    assert pose_features(p, J, every=3).shape == (14, 27)
    with pytest.raises(QualityError, match="every"):
        pose_features(p, J, every=0)


def _mmd2_by_hand(x, y, gamma):
    def k(a, b):
        return np.mean([[math.exp(-gamma * float(np.sum((u - v) ** 2))) for v in b] for u in a])

    return k(x, x) + k(y, y) - 2 * k(x, y)


def test_pose_mmd_zero_for_identical_sets_symmetric_and_as_computed_by_hand():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(30, 6)), rng.normal(0.5, 1.2, size=(25, 6))
    gamma = pooled_gamma({"a": a, "b": b})
    m = style_mmd({"a": a, "b": b}, {"a": a, "b": b}, gamma)
    assert abs(m["a"]["a"]) < 1e-12 and abs(m["b"]["b"]) < 1e-12
    assert m["a"]["b"] == pytest.approx(m["b"]["a"], rel=1e-12)
    assert m["a"]["b"] == pytest.approx(_mmd2_by_hand(a, b, gamma), rel=1e-9) and m["a"]["b"] > 0.05
    # the median heuristic, by hand: 1 / median of the squared distances between distinct pooled rows
    pooled = np.concatenate([a, b])
    d = [float(np.sum((pooled[i] - pooled[j]) ** 2)) for i in range(55) for j in range(i + 1, 55)]
    assert gamma == pytest.approx(1.0 / np.median(d), rel=1e-9)
    assert nearest_style({"a": 0.3, "b": 0.1, "c": 0.2}) == "b"


def test_take_content_and_the_commands_of_a_turning_take():
    assert take_content("dataset-2_walk-turn-left_elderly_004", "elderly") == "walk-turn-left"
    assert take_content("dataset-2_walk_normal_002", "normal") == "walk"
    assert take_content("dataset-2_walk_normal_002", "active") is None
    # a root path: 2 s straight along +z, then a quarter circle to the left (towards +x), then along +x
    t = np.linspace(0, math.pi / 2, 60)
    path = np.concatenate([np.stack([np.zeros(60), np.zeros(60), np.linspace(0, 2, 60)], 1),
                           np.stack([2 - 2 * np.cos(t), np.zeros(60), 2 + 2 * np.sin(t)], 1),
                           np.stack([np.linspace(2.05, 4, 60), np.zeros(60), np.full(60, 4.0)], 1)])
    h = travel_headings(path, FPS, 0.0)
    assert h[10] == pytest.approx(0.0, abs=1e-9) and h[-10] == pytest.approx(math.pi / 2, abs=0.02)
    pos = np.zeros((180, 10, 3))
    pos[:, 0] = path
    take = StyleTake("x", "slow", "walk-turn-left", pos)
    cfg = StyleFidelityConfig(lead_in_s=1.0, heading_smoothing_s=0.5)
    controls = take_controls(take, 0, FPS, {"slow": 1.0}, cfg)
    assert len(controls) == 30 + 180 and all(c.stick == (0.0, 1.0) and c.styles == {"slow": 1.0} for c in controls)
    assert controls[0].heading == 0.0 and controls[30].heading == 0.0
    assert controls[-1].heading == pytest.approx(math.pi / 2, abs=0.02)  # a left turn: yaw grows
    g, f = clip_measures(_walk(120, 1.0, 0.2), J, FPS, cfg)
    assert f.shape == (60 // cfg.pose_every, 27) and g.cadence_steps_min == pytest.approx(120, rel=0.05)


def _stats(x: float) -> GaitStats:
    return GaitStats(*(x * (i + 1) for i in range(5)))


def test_blends_between_and_monotonic():
    a, b = _stats(1.0), _stats(2.0)
    assert all(blends(a, b, [_stats(1.25), _stats(1.5), _stats(1.75)]).values())
    assert all(blends(b, a, [_stats(1.75), _stats(1.5), _stats(1.25)]).values())
    assert not any(blends(a, b, [_stats(1.25), _stats(2.3), _stats(1.75)]).values())  # outside the parents
    assert not any(blends(a, b, [_stats(1.6), _stats(1.3), _stats(1.75)]).values())  # between, not monotonic
    assert all(blends(a, b, [_stats(1.25), _stats(1.24), _stats(1.75)]).values())  # within the 5 % margin
    mid = GaitStats(2.5, 2.0, 3.0, 4.0, 9.9)  # speed outside (parents 1 and 2), the rest between
    assert blends(a, b, [mid, mid, mid]) == {"speed_m_s": False, **{k: True for k in GAIT_STATS[1:]}}


def test_noise_floor_widens_the_margin_of_near_equal_parents():
    a, b = GaitStats(1.0, 113.2, 1.2, 0.38, 1.0), GaitStats(1.5, 113.2, 1.4, 0.40, 5.0)  # equal cadences
    mids = [GaitStats(1.1, 113.9, 1.25, 0.385, 2.0), GaitStats(1.25, 112.9, 1.3, 0.39, 3.0),
            GaitStats(1.4, 113.9, 1.35, 0.395, 4.0)]
    strict = blends(a, b, mids)
    assert not strict["cadence_steps_min"] and all(v for k, v in strict.items() if k != "cadence_steps_min")
    floor = {"speed_m_s": 0.02, "cadence_steps_min": 1.1, "stride_m": 0.015, "arm_swing_m": 0.003,
             "trunk_lean_deg": 0.12}
    assert all(blends(a, b, mids, floor=floor).values())  # 0.7 steps/min off is within the 1.1 floor
    assert not blends(a, b, [*mids[:2], GaitStats(1.4, 115.0, 1.35, 0.395, 4.0)], floor=floor)["cadence_steps_min"]
    checks = blend_checks(a, b, [mids[0], GaitStats(1.0, 113.2, 1.3, 0.39, 3.0), mids[2]])
    assert checks["speed_m_s"] == (True, False)  # 1.1 then 1.0: between the parents, not monotonic
    runs = {"x": [a, GaitStats(1.01, 112.5, 1.2, 0.38, 1.1)], "y": [b, GaitStats(1.5, 113.2, 1.43, 0.40, 5.0)]}
    got = noise_floor(runs)
    assert got["cadence_steps_min"] == pytest.approx(0.7) and got["stride_m"] == pytest.approx(0.03)
    assert got["speed_m_s"] == pytest.approx(0.01) and got["trunk_lean_deg"] == pytest.approx(0.1)


def test_style_mixing_of_a_model_that_interpolates_and_one_that_does_not():
    def model(overshoot: float):
        def generate(controls):
            w = controls[0].styles
            hz = 0.8 * w.get("slow", 0.0) + 1.2 * w.get("fast", 0.0) + 0.6 * w.get("odd", 0.0)
            mixed = sum(v > 0 for v in w.values()) > 1
            return _walk(len(controls) + 1, hz + (overshoot if mixed else 0.0), 0.2)

        return generate

    cfg = MixingConfig(seconds=4.0, measure_s=3.0)
    good = style_mixing(model(0.0), ("slow", "fast", "odd"), J, FPS, cfg)
    assert good["pair_count"] == 3 and set(good["pairs"]) == {"slow+fast", "slow+odd", "fast+odd"}
    assert good["pairs_blending_each"]["cadence_steps_min"] == 3 and good["pairs_blending_each"]["speed_m_s"] == 3
    assert good["noise_floor"]["cadence_steps_min"] < 3 and len(good["pure_repeats"]["stats"]["slow"]) == 5
    bad = style_mixing(model(0.5), ("slow", "fast", "odd"), J, FPS, cfg)  # every mix steps faster than both
    assert bad["pairs_blending_each"]["cadence_steps_min"] == 0 and bad["pairs_blending_all_five"] == 0
    assert bad["pairs_blending_each_noise_aware"]["cadence_steps_min"] == 0
    assert bad["pairs_monotonic_each"]["cadence_steps_min"] == 0 and bad["pairs_between_each"]["cadence_steps_min"] == 0
    mix = bad["pairs"]["slow+fast"]["mixes"]
    assert len(mix) == 3 and mix[1]["cadence_steps_min"] == pytest.approx((1.0 + 0.5) * 120, rel=0.05)
    with pytest.raises(ConfigError, match="weights"):
        MixingConfig(weights=(0.5, 0.25))


def test_the_shipped_model_on_real_takes(bandai_dir, one_torch_thread):
    """Two styles, two straight walks each, 6 s: the generated elderly is nearest real elderly, not active."""
    from artimo.motion import read_bvh
    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.runtime.character import read_character
    from artimo.policy.runtime.generate import default_checkpoint

    ckpt = default_checkpoint()
    generator, layout, norm = load_generator(ckpt)
    character = read_character(ckpt)
    real = []
    for style, numbers in (("elderly", (4, 5)), ("active", (8, 23))):
        for n in numbers:
            m = read_bvh(bandai_dir / "data" / f"dataset-2_walk_{style}_{n:03d}.bvh")
            _, p = m.global_transforms()
            p = p[:, [m.skeleton.names.index(j) for j in layout.joints]][: round(6 * m.fps)]
            real.append(StyleTake(f"walk_{style}_{n}", style, "walk", p))
    joints = GaitJoints.from_names(layout.joints, character.profile)
    cfg = StyleFidelityConfig(lead_in_s=2.0)
    out = style_fidelity(real, controller_generate(generator, layout, norm, character), joints, layout.fps, cfg)
    assert out["real"]["elderly"]["mean"]["speed_m_s"] < 0.9 < out["real"]["active"]["mean"]["speed_m_s"]
    assert out["own_style_nearest"] == 2
    el = out["generated"]["elderly"]
    assert el["pose_mmd2"]["elderly"] < el["pose_mmd2"]["active"]
    assert all(v is not None and math.isfinite(v) for v in el["z"].values())
