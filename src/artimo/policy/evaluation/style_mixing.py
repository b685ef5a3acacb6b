"""Whether style mixes blend: for every pair of styles at 25 / 50 / 75 %, each gait statistic between the
two parents' and moving monotonically from one to the other (issue 22's goal 3: at least 18 of 21
pairs for all five statistics).

Every clip, pure styles and mixes alike, is the same command: a full-stick straight walk of
``seconds`` from standing, of which the last ``measure_s`` are measured
(:mod:`artimo.policy.evaluation.gait_stats`). The parents are the model's own pure styles (the question is
whether the model interpolates between what it does, not whether it does each style right: that is
:mod:`artimo.policy.evaluation.style_fidelity`). A statistic *blends* when every mix lies within
``[min, max]`` of the parents widened by ``tolerance`` times their gap, and the sequence parent a,
25, 50, 75 %, parent b has no step against the overall direction larger than that same margin.

That strict margin is ill-posed where two parents are nearly equal: normal and youthful both walk at
113.2 steps/min, and 5 % of a zero gap is far below what the measure resolves (the same pure walk
measured over 9 to 11 s moves its cadence by up to 1.1 steps/min, its speed by up to 0.02 m/s). The
*noise-aware* count widens the margin to ``max(tolerance x gap, noise floor)``, the floor per
statistic being the largest range, over the pure styles, of that statistic across walks of
``noise_seconds`` (the same command, only the clip's length differs, so only where the measured
window falls in the gait cycle changes). Both counts are reported.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from artimo.control.command import Control
from artimo.errors import ConfigError
from artimo.policy.evaluation.gait_stats import GAIT_STATS, GaitJoints, GaitStats, gait_stats
from artimo.policy.evaluation.style_fidelity import GenerateFn

__all__ = ["MixingConfig", "blend_checks", "blends", "noise_floor", "style_mixing", "walk_stats"]


@dataclasses.dataclass(frozen=True)
class MixingConfig:
    """Settings of :func:`style_mixing`.

    Attributes:
        weights: the second style's weights of the mixes (the first gets 1 - w).
        seconds: length of every straight walk (s); measure_s: its last seconds measured (s).
        tolerance: margin, as a fraction of the parents' gap, for "between" and "monotonic".
        noise_seconds: other lengths (s) of the pure styles' walks for the noise floor (empty: no
            floor, only the strict count).
    """

    weights: tuple[float, ...] = (0.25, 0.5, 0.75)
    seconds: float = 10.0
    measure_s: float = 6.0
    tolerance: float = 0.05
    noise_seconds: tuple[float, ...] = (9.0, 9.5, 10.5, 11.0)

    def __post_init__(self) -> None:
        if not self.weights or not all(0 < w < 1 for w in self.weights) or list(self.weights) != sorted(self.weights):
            raise ConfigError(f"MixingConfig: weights in (0, 1), increasing, expected, got {self.weights}")
        if not 0 < self.measure_s <= self.seconds or self.tolerance < 0:
            raise ConfigError(f"MixingConfig: 0 < measure_s <= seconds and tolerance >= 0 expected, got {self}")
        if not all(self.measure_s <= t for t in self.noise_seconds):
            raise ConfigError(f"MixingConfig: every noise_seconds at least measure_s expected, got {self}")


def blend_checks(a: GaitStats, b: GaitStats, mids: Sequence[GaitStats], tolerance: float = 0.05,
                 floor: Mapping[str, float] | None = None) -> dict[str, tuple[bool, bool]]:
    """Per statistic ``(between, monotonic)``: every mix of ``mids`` (in order of weight) lies between parents
    ``a`` and ``b``; the sequence a, mids..., b has no step against its direction; both within a margin of
    ``tolerance`` times the parents' gap, or of ``floor[statistic]`` (the measure's noise, same unit) where
    that is larger."""
    out = {}
    for name in GAIT_STATS:
        va, vb = getattr(a, name), getattr(b, name)
        seq = [va, *(getattr(m, name) for m in mids), vb]
        lo, hi = min(va, vb), max(va, vb)
        tol = max(tolerance * (hi - lo), floor[name] if floor else 0.0) + 1e-9
        between = all(lo - tol <= v <= hi + tol for v in seq[1:-1])
        d = np.diff(seq)
        out[name] = (bool(between), bool(np.all(d >= -tol) or np.all(d <= tol)))
    return out


def blends(a: GaitStats, b: GaitStats, mids: Sequence[GaitStats], tolerance: float = 0.05,
           floor: Mapping[str, float] | None = None) -> dict[str, bool]:
    """Per statistic: between and monotonic (:func:`blend_checks`)."""
    return {k: between and monotone for k, (between, monotone) in blend_checks(a, b, mids, tolerance, floor).items()}


def walk_stats(generate: GenerateFn, styles: dict[str, float], joints: GaitJoints, fps: float,
               cfg: MixingConfig) -> GaitStats:
    """The gait statistics of a full-stick straight walk in ``styles`` (the last ``measure_s`` of ``seconds``)."""
    pos = generate([Control(stick=(0.0, 1.0), styles=styles)] * round(cfg.seconds * fps))
    return gait_stats(pos[-round(cfg.measure_s * fps) :], joints, fps)


def noise_floor(runs: Mapping[str, Sequence[GaitStats]]) -> dict[str, float]:
    """Per statistic, the largest range (max - min) over the styles of ``runs`` (per style, the statistics of
    repeated walks that differ only in length)."""
    return {k: max(float(np.ptp([getattr(r, k) for r in rs])) for rs in runs.values()) for k in GAIT_STATS}


def style_mixing(generate: GenerateFn, styles: Sequence[str], joints: GaitJoints, fps: float,
                 cfg: MixingConfig = MixingConfig()) -> dict[str, Any]:
    """Every pair of ``styles`` mixed at ``cfg.weights``: the statistics and whether each blends.

    Returns:
        a JSON-ready dict: ``pure`` (each style's statistics); ``pairs`` (per ``a+b``: the mixes'
        statistics, ``blends`` per statistic, its two parts ``between`` and ``monotonic``, ``all_five``,
        and with a noise floor ``blends_noise_aware`` and ``all_five_noise_aware``); per statistic over
        the pairs, with the strict margin, ``pairs_blending_each``, ``pairs_between_each`` and
        ``pairs_monotonic_each``; ``pairs_blending_all_five``; ``pair_count``; with a floor also
        ``noise_floor`` (per statistic), ``pure_repeats`` and the noise-aware
        ``pairs_blending_all_five_noise_aware`` and ``pairs_blending_each_noise_aware``.
    """
    pure = {s: walk_stats(generate, {s: 1.0}, joints, fps, cfg) for s in styles}
    floor = None
    repeats: dict[str, list[GaitStats]] = {}
    if cfg.noise_seconds:
        for s in styles:
            repeats[s] = [pure[s], *(walk_stats(generate, {s: 1.0}, joints, fps, dataclasses.replace(cfg, seconds=t))
                                     for t in cfg.noise_seconds)]
        floor = noise_floor(repeats)
    pairs: dict[str, dict[str, Any]] = {}
    for a, b in itertools.combinations(styles, 2):
        mids = [walk_stats(generate, {a: 1.0 - w, b: w}, joints, fps, cfg) for w in cfg.weights]
        checks = blend_checks(pure[a], pure[b], mids, cfg.tolerance)
        ok = {k: c[0] and c[1] for k, c in checks.items()}
        pair: dict[str, Any] = {"mixes": [m.as_dict() for m in mids], "blends": ok, "all_five": all(ok.values()),
                                "between": {k: c[0] for k, c in checks.items()},
                                "monotonic": {k: c[1] for k, c in checks.items()}}
        if floor is not None:
            ok_n = blends(pure[a], pure[b], mids, cfg.tolerance, floor)
            pair.update(blends_noise_aware=ok_n, all_five_noise_aware=all(ok_n.values()))
        pairs[f"{a}+{b}"] = pair
    out: dict[str, Any] = {
        "pure": {s: v.as_dict() for s, v in pure.items()},
        "pairs": pairs,
        "pair_count": len(pairs),
        "pairs_blending_all_five": sum(p["all_five"] for p in pairs.values()),
        "pairs_blending_each": {k: sum(p["blends"][k] for p in pairs.values()) for k in GAIT_STATS},
        "pairs_between_each": {k: sum(p["between"][k] for p in pairs.values()) for k in GAIT_STATS},
        "pairs_monotonic_each": {k: sum(p["monotonic"][k] for p in pairs.values()) for k in GAIT_STATS},
    }
    if floor is not None:
        out.update(
            noise_floor={k: round(v, 4) for k, v in floor.items()},
            pure_repeats={"seconds": [cfg.seconds, *cfg.noise_seconds],
                          "stats": {s: [r.as_dict() for r in rs] for s, rs in repeats.items()}},
            pairs_blending_all_five_noise_aware=sum(p["all_five_noise_aware"] for p in pairs.values()),
            pairs_blending_each_noise_aware={k: sum(p["blends_noise_aware"][k] for p in pairs.values())
                                             for k in GAIT_STATS},
        )
    return out
