"""How fast each style walks, runs and turns in the training takes (issue 22: speeds per style).

Speed in the Bandai takes comes with the style: real elderly walks at about 0.8 m/s, active at 1.5.
A controller that maps a full stick to one speed for every style (1.2 m/s) makes every style walk like
the average one. :func:`measure_style_gaits` measures, per style, the root speed of its walking and
running samples (median and 10th / 90th percentiles, m/s; walking from its straight walks when it has any, as
a full stick forward asks for) and the turn rate of its turning samples
(median of ``|yaw rate|``, deg/s), from the root update ``Y[root_update] = (dx, dyaw, dz)`` per frame
that ``artimo prepare`` computes (the same root the controller moves). The first and last
``trim_s`` of each take (starting and stopping) are left out. The table travels in the layout
(:attr:`artimo.policy.data.layout.Layout.style_gaits`), so every dataset and checkpoint carries it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from artimo.errors import DatasetError

__all__ = ["StyleGait", "content_gait", "gaits_from_json", "gaits_to_json", "measure_style_gaits"]

_RUN_CODES = {"FR", "BR", "SR"}
_WALK_CODES = {"FW", "BW", "SW", "TR1", "TR2", "TR3"}


@dataclasses.dataclass(frozen=True)
class StyleGait:
    """One style's speeds (m/s) and turn rate (deg/s) in the training takes.

    Attributes:
        style: the style name.
        walk, run: median root speed of its walking / running samples (None: no such samples).
        walk_p10, walk_p90, run_p10, run_p90: their 10th and 90th percentiles.
        turn_deg_s: median ``|yaw rate|`` of its turning takes (None: none).
        walk_samples, run_samples: how many samples each statistic is over.
    """

    style: str
    walk: float | None
    walk_p10: float | None
    walk_p90: float | None
    run: float | None
    run_p10: float | None
    run_p90: float | None
    turn_deg_s: float | None
    walk_samples: int = 0
    run_samples: int = 0


def content_gait(content: str) -> str | None:
    """``"walk"``, ``"run"`` or None (idle or unknown) for a take's content label (Bandai or 100STYLE)."""
    c = content.strip()
    if c.upper() in _RUN_CODES or "run" in c.lower():
        return "run"
    if c.upper() in _WALK_CODES or "walk" in c.lower():
        return "walk"
    return None


def _turning(content: str) -> bool:
    return "turn" in content.lower() or content.upper().startswith("TR")


def _stats(v: np.ndarray) -> tuple[float | None, float | None, float | None]:
    if v.size == 0:
        return None, None, None
    p10, p50, p90 = np.percentile(v, [10, 50, 90])
    return round(float(p50), 4), round(float(p10), 4), round(float(p90), 4)


def measure_style_gaits(root_update: np.ndarray, take: np.ndarray, frame: np.ndarray, mirrored: np.ndarray,
                        styles: Sequence[str], contents: Sequence[str], fps: float,
                        trim_s: float = 1.0) -> tuple[StyleGait, ...]:
    """Per style, its walking and running speeds and its turn rate.

    Args:
        root_update: ``(N, 3)`` per-sample root update ``(dx, dyaw, dz)``: m and rad per frame.
        take: ``(N,)`` take index of each sample; frame: ``(N,)`` its frame; mirrored: ``(N,)`` bool
            (mirrored copies count once: only the originals are used).
        styles, contents: ``(T,)`` each take's style and content labels.
        fps: frames per second.
        trim_s: seconds left out at each end of every take.

    Raises:
        DatasetError: arrays of different lengths.
    """
    ru = np.asarray(root_update, dtype=np.float64)
    n = len(ru)
    if ru.shape != (n, 3) or not (len(take) == len(frame) == len(mirrored) == n):
        raise DatasetError(f"style gaits: expected root_update (N, 3) and (N,) take/frame/mirrored, got {ru.shape}, "
                           f"{np.shape(take)}, {np.shape(frame)}, {np.shape(mirrored)}")
    if len(styles) != len(contents):
        raise DatasetError(f"style gaits: {len(styles)} take styles but {len(contents)} contents")
    take = np.asarray(take)
    frame = np.asarray(frame)
    last = np.zeros(len(styles), dtype=np.int64)
    np.maximum.at(last, take, frame)
    trim = int(round(trim_s * fps))
    keep = ~np.asarray(mirrored, bool) & (frame >= trim) & (frame <= last[take] - trim)
    speed = np.hypot(ru[:, 0], ru[:, 2]) * fps
    yaw_rate = np.degrees(np.abs(ru[:, 1])) * fps
    style_of = np.array(styles)[take]
    gait_of = np.array([content_gait(c) or "" for c in contents])[take]
    turning = np.array([_turning(c) for c in contents])[take]
    out = []
    for s in sorted(set(styles)):
        mine = keep & (style_of == s)
        walking = mine & (gait_of == "walk")
        straight = walking & ~turning  # a full stick forward is a straight walk (turns are slower)
        walk, run = speed[straight if straight.any() else walking], speed[mine & (gait_of == "run")]
        turns = yaw_rate[mine & turning]
        w50, w10, w90 = _stats(walk)
        r50, r10, r90 = _stats(run)
        out.append(StyleGait(s, w50, w10, w90, r50, r10, r90,
                             None if turns.size == 0 else round(float(np.median(turns)), 2),
                             int(walk.size), int(run.size)))
    return tuple(out)


def gaits_to_json(gaits: Sequence[StyleGait]) -> list[dict]:
    """The table as JSON-ready dicts (the layout's ``style_gaits``)."""
    return [dataclasses.asdict(g) for g in gaits]


def gaits_from_json(data: object, where: str = "style_gaits") -> tuple[StyleGait, ...]:
    """Parse :func:`gaits_to_json`'s form; raises :class:`DatasetError` naming the entry that is wrong."""
    if not isinstance(data, list):
        raise DatasetError(f"{where}: expected a list of per-style entries, got {type(data).__name__}")
    names = [f.name for f in dataclasses.fields(StyleGait)]
    out = []
    for i, d in enumerate(data):
        if not isinstance(d, dict) or "style" not in d:
            raise DatasetError(f"{where}[{i}]: expected an object with a 'style', got {d!r}")
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise DatasetError(f"{where}[{i}]: unknown keys {unknown}; expected {names}")
        for k, v in d.items():
            if k != "style" and v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise DatasetError(f"{where}[{i}].{k}: expected a finite number >= 0 or null, got {v!r}")
        out.append(StyleGait(**d))
    return tuple(out)
