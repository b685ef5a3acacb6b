"""Between-seed spread (issue 22, item 2): phase alignment, the per-joint spread and APD against by-hand values,
and the latent draws' variation scale in the run-time networks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from tests.policy.test_style_fidelity import FPS, J, _walk

from artimo.errors import ConfigError, ControlError
from artimo.policy.evaluation.motion_quality import QualityError
from artimo.policy.evaluation.seed_spread import SpreadConfig, aligned_windows, clip_spread, phase_start
from artimo.policy.models.generator import Generator
from artimo.policy.models.registry import build_generator
from artimo.policy.models.synthetic import synthetic_layout, tiny_model_config
from artimo.policy.runtime.controller_config import ControllerConfig
from artimo.policy.runtime.generate import TorchNetwork

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_phase_start_is_the_first_left_contact_after_the_skip():
    # the left foot lands at frames 0, 30, 60, ...: it arrives there from mid-air, so it is first low *and
    # slow* (the backward difference) one frame later: 31, 61, ...
    p = _walk(300, 1.0, 0.2)
    assert phase_start(p, J, FPS, SpreadConfig(skip_s=0.5)) == 31
    assert phase_start(p, J, FPS, SpreadConfig(skip_s=1.1)) == 61
    # a clip started half a cycle later is aligned to the same phase
    assert phase_start(p[15:], J, FPS, SpreadConfig(skip_s=0.0)) == 16


def test_identical_clips_have_no_spread_and_a_shifted_joint_counts_its_share():
    p = _walk(300, 1.0, 0.2)
    same = clip_spread([p, p.copy(), p.copy()], J, FPS, SpreadConfig(skip_s=0.5, window_s=5.0))
    assert same["pose_m"] == 0.0 and same["apd_m"] == 0.0 and same["clips"] == 3 and same["window_s"] == 5.0
    q = p.copy()
    q[:, J.head, 1] += 0.09  # the head 9 cm higher in every frame: 1 joint of the 9 root-relative ones
    r = clip_spread([p, q], J, FPS, SpreadConfig(skip_s=0.5, window_s=5.0))
    assert r["pose_m"] == pytest.approx(0.09 / 9)
    assert r["apd_m"] == pytest.approx(0.09 * np.sqrt(150))  # one 9 cm offset in each of 150 frames
    # three clips: pairs (p, q), (p, q), (q, q') -> 2 of 3 pairs differ
    r3 = clip_spread([p, q, p.copy()], J, FPS, SpreadConfig(skip_s=0.5, window_s=5.0))
    assert r3["pose_m"] == pytest.approx(2 / 3 * 0.09 / 9)


def test_out_of_phase_clips_are_aligned_before_they_are_compared():
    p = _walk(330, 1.0, 0.2)
    aligned = clip_spread([p[:300], p[15:315]], J, FPS, SpreadConfig(skip_s=0.0, window_s=5.0))
    assert aligned["pose_m"] == pytest.approx(0.0, abs=1e-12)


def test_the_window_is_the_shortest_clip_and_bad_input_is_refused():
    p = _walk(300, 1.0, 0.2)
    w = aligned_windows([p, p[:200]], J, FPS, SpreadConfig(skip_s=0.5, window_s=10.0))
    assert w.shape == (2, 200 - 31, 9, 3)
    with pytest.raises(QualityError, match="at least 2 clips"):
        clip_spread([p], J, FPS)
    with pytest.raises(QualityError, match="under 1 s"):
        clip_spread([p, p[:50]], J, FPS, SpreadConfig(skip_s=0.5))
    with pytest.raises(ConfigError, match="window_s > 0"):
        SpreadConfig(window_s=0.0)


def _latent_model() -> tuple[Generator, np.ndarray]:
    """A tiny transformer with a 6-wide latent (random weights) and one condition ``x (dx,)``."""
    layout = synthetic_layout(joints=5, sensors=2, styles=3)
    cfg = tiny_model_config("transformer", 0.0)
    cfg.transformer = dataclasses.replace(cfg.transformer, latent_size=6)
    torch.manual_seed(0)
    g = build_generator(cfg, layout)
    return g, np.random.default_rng(0).standard_normal(layout.x.size).astype(np.float32)


def test_variation_scales_the_latent_draws():
    g, x = _latent_model()
    zero = TorchNetwork(g, seed=1, stochastic=False, jit=False)(x)
    assert np.array_equal(TorchNetwork(g, seed=1, variation=0.0, jit=False)(x), zero)
    one = TorchNetwork(g, seed=1, variation=1.0, jit=False)(x)
    big = TorchNetwork(g, seed=1, variation=3.0, jit=False)(x)
    assert not np.allclose(one, zero)
    assert np.abs(big - zero).mean() > np.abs(one - zero).mean()
    with pytest.raises(ControlError, match="variation must be a finite number >= 0"):
        ControllerConfig(variation=-1.0)
    with pytest.raises(ControlError, match="variation"):
        ControllerConfig(variation=float("nan"))


def test_a_held_latent_is_one_draw_for_every_frame():
    g, x = _latent_model()
    held = TorchNetwork(g, seed=3, hold=True, jit=False)
    fresh = TorchNetwork(g, seed=3, jit=False)
    first = held(x)
    np.testing.assert_array_equal(first, fresh(x))  # the same first draw from the same seed
    np.testing.assert_array_equal(held(x), first)  # held: the same draw again
    assert not np.allclose(fresh(x), first)  # per frame: a new draw
    other = TorchNetwork(g, seed=4, hold=True, jit=False)
    assert not np.allclose(other(x), first)  # another seed, another held draw
    off = TorchNetwork(g, seed=3, hold=True, stochastic=False, jit=False)
    np.testing.assert_array_equal(off(x), off(x))
    assert ControllerConfig(latent_hold=True).latent_hold
