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
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from artimo.control.command import Control
from artimo.errors import ConfigError
from artimo.policy.evaluation.gait_stats import GAIT_STATS, GaitJoints, GaitStats, gait_stats
from artimo.policy.evaluation.style_fidelity import GenerateFn

__all__ = ["MixingConfig", "blends", "style_mixing", "walk_stats"]


@dataclasses.dataclass(frozen=True)
class MixingConfig:
    """Settings of :func:`style_mixing`.

    Attributes:
        weights: the second style's weights of the mixes (the first gets 1 - w).
        seconds: length of every straight walk (s); measure_s: its last seconds measured (s).
        tolerance: margin, as a fraction of the parents' gap, for "between" and "monotonic".
    """

    weights: tuple[float, ...] = (0.25, 0.5, 0.75)
    seconds: float = 10.0
    measure_s: float = 6.0
    tolerance: float = 0.05

    def __post_init__(self) -> None:
        if not self.weights or not all(0 < w < 1 for w in self.weights) or list(self.weights) != sorted(self.weights):
            raise ConfigError(f"MixingConfig: weights in (0, 1), increasing, expected, got {self.weights}")
        if not 0 < self.measure_s <= self.seconds or self.tolerance < 0:
            raise ConfigError(f"MixingConfig: 0 < measure_s <= seconds and tolerance >= 0 expected, got {self}")


def blends(a: GaitStats, b: GaitStats, mids: Sequence[GaitStats], tolerance: float = 0.05) -> dict[str, bool]:
    """Per statistic: every mix of ``mids`` (in order of weight) lies between parents ``a`` and ``b`` and the
    sequence a, mids..., b is monotonic, both within ``tolerance`` times the parents' gap."""
    out = {}
    for name in GAIT_STATS:
        va, vb = getattr(a, name), getattr(b, name)
        seq = [va, *(getattr(m, name) for m in mids), vb]
        lo, hi = min(va, vb), max(va, vb)
        tol = tolerance * (hi - lo) + 1e-9
        between = all(lo - tol <= v <= hi + tol for v in seq[1:-1])
        d = np.diff(seq)
        monotone = bool(np.all(d >= -tol) or np.all(d <= tol))
        out[name] = bool(between and monotone)
    return out


def walk_stats(generate: GenerateFn, styles: dict[str, float], joints: GaitJoints, fps: float,
               cfg: MixingConfig) -> GaitStats:
    """The gait statistics of a full-stick straight walk in ``styles`` (the last ``measure_s`` of ``seconds``)."""
    pos = generate([Control(stick=(0.0, 1.0), styles=styles)] * round(cfg.seconds * fps))
    return gait_stats(pos[-round(cfg.measure_s * fps) :], joints, fps)


def style_mixing(generate: GenerateFn, styles: Sequence[str], joints: GaitJoints, fps: float,
                 cfg: MixingConfig = MixingConfig()) -> dict[str, Any]:
    """Every pair of ``styles`` mixed at ``cfg.weights``: the statistics and whether each blends.

    Returns:
        a JSON-ready dict: ``pure`` (each style's statistics), ``pairs`` (per ``a+b``: the mixes'
        statistics, ``blends`` per statistic, ``all_five``), ``pairs_blending_all_five``,
        ``pairs_blending_each`` (per statistic) and ``pairs``' count.
    """
    pure = {s: walk_stats(generate, {s: 1.0}, joints, fps, cfg) for s in styles}
    pairs: dict[str, dict[str, Any]] = {}
    for a, b in itertools.combinations(styles, 2):
        mids = [walk_stats(generate, {a: 1.0 - w, b: w}, joints, fps, cfg) for w in cfg.weights]
        ok = blends(pure[a], pure[b], mids, cfg.tolerance)
        pairs[f"{a}+{b}"] = {"mixes": [m.as_dict() for m in mids], "blends": ok, "all_five": all(ok.values())}
    return {
        "pure": {s: v.as_dict() for s, v in pure.items()},
        "pairs": pairs,
        "pair_count": len(pairs),
        "pairs_blending_all_five": sum(p["all_five"] for p in pairs.values()),
        "pairs_blending_each": {k: sum(p["blends"][k] for p in pairs.values()) for k in GAIT_STATS},
    }
