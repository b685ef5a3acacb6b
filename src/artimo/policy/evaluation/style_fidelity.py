"""Style fidelity that does not saturate: per style, gait statistics as z-scores and pose MMD to every
real style, on validation takes that training never saw (issue 22).

For every real take of a style (the validation takes of a prepared dataset, :func:`validation_takes`, by
default the walking content: straight walks and left and right turns), the model walks the **same
commands** in that style (:func:`take_controls`): a full stick (walking), its heading following the
take's own direction of travel (smoothed over ``heading_smoothing_s``, relative to where the take
starts), after a lead-in of ``lead_in_s`` of straight walking (the capture starts in stride, the
controller from standing). The speed is the model's and the controller's own (the style's speed from
the checkpoint), so it is measured, not copied. The generated clip is cut to the take's length, and both
lose ``trim_s`` at either end. One function, :func:`clip_measures`, then measures real and generated
clips alike:

- the five gait statistics (:mod:`artimo.policy.evaluation.gait_stats`); per style the generated mean
  over takes as z-scores against the real takes' mean and standard deviation (ddof 1);
- pose features (:func:`artimo.policy.evaluation.pose_mmd.pose_features`, every ``pose_every``-th frame);
  MMD² from each generated style to each real style (Gaussian kernel, median-heuristic bandwidth over
  the pooled real poses: :mod:`artimo.policy.evaluation.pose_mmd`); the nearest real style should be
  its own. As a floor, real *training* takes of each style are scored the same way against the
  validation takes (:func:`style_fidelity` with ``floor_takes``).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
from scipy.ndimage import uniform_filter1d

from artimo.control.command import Control
from artimo.errors import ConfigError
from artimo.policy.data.dataset import TRAIN, VALIDATION, PreparedDataset
from artimo.policy.evaluation.gait_stats import GAIT_STATS, GaitJoints, GaitStats, gait_stats, z_scores
from artimo.policy.evaluation.motion_quality import QualityError
from artimo.policy.evaluation.pose_mmd import nearest_style, pooled_gamma, pose_features, style_mmd
from artimo.policy.evaluation.rollout import real_clip, style_columns

__all__ = [
    "GenerateFn",
    "StyleFidelityConfig",
    "StyleTake",
    "clip_measures",
    "controller_generate",
    "dataset_takes",
    "floor_takes",
    "style_fidelity",
    "take_content",
    "take_controls",
    "travel_headings",
    "validation_takes",
]

log = logging.getLogger(__name__)

#: controls -> world joint positions ``(len(controls) + 1, J, 3)`` (m), the first row the starting pose
GenerateFn = Callable[[Sequence[Control]], np.ndarray]


@dataclasses.dataclass(frozen=True)
class StyleFidelityConfig:
    """Settings of :func:`style_fidelity`.

    Attributes:
        contents: the take contents measured (the name part before the style, ``dataset-2_walk-turn-left_
            elderly_004`` -> ``walk-turn-left``); walking, so that the gait statistics mean the same.
        trim_s: seconds left out at either end of every clip, real and generated (s).
        lead_in_s: straight walking before the take's commands start (s; the controller starts standing).
        heading_smoothing_s: window of the moving average of the take's root velocity that gives its
            direction of travel (s; one stride, so the sway of the hips drops out).
        max_seconds: longest part of a take used (s).
        pose_every: keep every n-th frame for the pose MMD.
        min_takes: styles with fewer real takes are left out (a z-score needs a spread).
        mmd_gamma: kernel parameter (1/m²); None: median heuristic over the pooled real poses.
        seed: seed of the bandwidth's sample and of the floor's subsample.
        floor_frames: at most this many pose frames per style from the training takes (the floor).
    """

    contents: tuple[str, ...] = ("walk", "walk-turn-left", "walk-turn-right")
    trim_s: float = 1.0
    lead_in_s: float = 3.0
    heading_smoothing_s: float = 1.0
    max_seconds: float = 20.0
    pose_every: int = 3
    min_takes: int = 2
    mmd_gamma: float | None = None
    seed: int = 0
    floor_frames: int = 2000

    def __post_init__(self) -> None:
        if min(self.trim_s, self.lead_in_s, self.heading_smoothing_s) < 0 or self.max_seconds <= 2 * self.trim_s:
            raise ConfigError(f"StyleFidelityConfig: times >= 0 and max_seconds > 2 trim_s expected, got {self}")
        if self.pose_every < 1 or self.min_takes < 2 or self.floor_frames < 1:
            raise ConfigError(f"StyleFidelityConfig: pose_every, floor_frames >= 1, min_takes >= 2 expected: {self}")


@dataclasses.dataclass(frozen=True)
class StyleTake:
    """One real take: ``name``, ``style``, ``content`` and world joint ``positions (F, J, 3)`` (m, y up)."""

    name: str
    style: str
    content: str
    positions: np.ndarray


def take_content(name: str, style: str) -> str | None:
    """The content of a take named ``..._{content}_{style}_{number}`` (Bandai), else None."""
    parts = name.split("_")
    if style not in parts[1:]:
        return None
    return parts[parts.index(style, 1) - 1]


def dataset_takes(data: PreparedDataset, split: int, cfg: StyleFidelityConfig) -> list[StyleTake]:
    """The non-mirrored takes of one split of ``data`` whose content is in ``cfg.contents``, positions in the
    layout's joint order integrated from the real Y (:func:`artimo.policy.evaluation.rollout.real_clip`)."""
    cols = style_columns(data.layout)[data.layout.pivot]
    rows = data.indices(split)
    rows = rows[~data.mirrored[rows]]
    cap = round(cfg.max_seconds * data.layout.fps)
    out = []
    for t in np.unique(data.take[rows]):
        r = rows[data.take[rows] == t]
        r = r[np.argsort(data.frame[r])][:cap]
        style = data.layout.styles[int(np.argmax(data.x[r[0], cols]))]
        content = take_content(data.takes[int(t)], style)
        if content in cfg.contents and len(r) > 2 * cfg.trim_s * data.layout.fps + 4:
            out.append(StyleTake(data.takes[int(t)], style, content, real_clip(data, r).positions))
    return out


def validation_takes(data: PreparedDataset, cfg: StyleFidelityConfig) -> list[StyleTake]:
    """The validation takes of ``data`` that :func:`style_fidelity` measures (see :func:`dataset_takes`)."""
    return dataset_takes(data, VALIDATION, cfg)


def travel_headings(root: np.ndarray, fps: float, smoothing_s: float) -> np.ndarray:
    """Direction of travel ``(F,)`` (rad, yaw about +Y, forward ``(sin, 0, cos)``, unwrapped) of a root
    path ``(F, 3)``: the yaw of its velocity averaged over ``smoothing_s``."""
    v = np.gradient(np.asarray(root, dtype=np.float64)[:, [0, 2]], axis=0)
    if smoothing_s > 0:
        v = uniform_filter1d(v, max(1, round(smoothing_s * fps)), axis=0, mode="nearest")
    return np.unwrap(np.arctan2(v[:, 0], v[:, 1]))


def take_controls(take: StyleTake, root: int, fps: float, styles: dict[str, float],
                  cfg: StyleFidelityConfig) -> list[Control]:
    """The commands that walk ``take``'s path in ``styles``: ``lead_in_s`` of full stick at heading 0, then
    one full-stick control per frame of the take, its heading the take's travel direction relative to
    its first frame's."""
    h = travel_headings(take.positions[:, root], fps, cfg.heading_smoothing_s)
    h = h - h[0]
    lead = [Control(stick=(0.0, 1.0), heading=0.0, styles=styles)] * round(cfg.lead_in_s * fps)
    return lead + [Control(stick=(0.0, 1.0), heading=float(a), styles=styles) for a in h]


def clip_measures(positions: np.ndarray, joints: GaitJoints, fps: float,
                  cfg: StyleFidelityConfig) -> tuple[GaitStats, np.ndarray]:
    """What is compared, for a real or a generated clip ``(F, J, 3)``: ``trim_s`` off either end, then its
    gait statistics and pose features ``(n, 3 (J - 1))``."""
    w = round(cfg.trim_s * fps)
    p = np.asarray(positions)[w : len(positions) - w]
    if len(p) < 4:
        raise QualityError(f"style fidelity: a clip of {len(positions)} frames is too short to trim {cfg.trim_s} s")
    return gait_stats(p, joints, fps), pose_features(p, joints, cfg.pose_every)


def _generated(generate: GenerateFn, take: StyleTake, joints: GaitJoints, fps: float,
               cfg: StyleFidelityConfig) -> np.ndarray:
    """The generated counterpart of ``take``: its commands in its style, cut to the take's frames."""
    controls = take_controls(take, joints.root, fps, {take.style: 1.0}, cfg)
    pos = generate(controls)
    return pos[len(pos) - len(take.positions) :]


def _mean_std(stats: Sequence[GaitStats]) -> tuple[GaitStats, dict[str, float]]:
    """The mean over clips (unrounded, for the z-scores) and the standard deviation (ddof 1, rounded)."""
    arr = np.array([[getattr(s, k) for k in GAIT_STATS] for s in stats])
    sd = arr.std(0, ddof=1) if len(arr) > 1 else np.zeros(len(GAIT_STATS))
    mean = GaitStats(*(float(v) for v in arr.mean(0)))
    return mean, {k: round(float(v), 4) for k, v in zip(GAIT_STATS, sd, strict=True)}


def _group(takes: Sequence[StyleTake], joints: GaitJoints, fps: float, cfg: StyleFidelityConfig,
           clips: Sequence[np.ndarray] | None = None) -> tuple[dict[str, list[GaitStats]], dict[str, np.ndarray]]:
    """Per style: the gait statistics of every clip and the pooled pose features."""
    stats: dict[str, list[GaitStats]] = {}
    poses: dict[str, list[np.ndarray]] = {}
    for i, t in enumerate(takes):
        g, f = clip_measures(t.positions if clips is None else clips[i], joints, fps, cfg)
        stats.setdefault(t.style, []).append(g)
        poses.setdefault(t.style, []).append(f)
    return stats, {s: np.concatenate(v) for s, v in poses.items()}


def _floor(floor_takes: Sequence[StyleTake], real_pose: dict[str, np.ndarray], gamma: float, joints: GaitJoints,
           fps: float, cfg: StyleFidelityConfig) -> dict[str, Any]:
    """Real training takes scored like a model: how near the measure puts real motion to its own style."""
    rng = np.random.default_rng(cfg.seed)
    _, pose = _group([t for t in floor_takes if t.style in real_pose], joints, fps, cfg)
    pose = {s: p[np.sort(rng.choice(len(p), min(len(p), cfg.floor_frames), replace=False))] for s, p in pose.items()}
    mmd = style_mmd(pose, real_pose, gamma)
    return {
        "what": "real training takes of each style (the same contents, at most floor_frames pose frames) "
                "against the real validation takes",
        "takes": sum(t.style in real_pose for t in floor_takes),
        "pose_mmd2": {g: {r: round(v, 5) for r, v in row.items()} for g, row in mmd.items()},
        "nearest_by_pose_mmd": {g: nearest_style(row) for g, row in mmd.items()},
        "own_style_nearest": sum(nearest_style(row) == g for g, row in mmd.items()),
    }


def style_fidelity(real: Sequence[StyleTake], generate: GenerateFn, joints: GaitJoints, fps: float,
                   cfg: StyleFidelityConfig = StyleFidelityConfig(),
                   floor_takes: Sequence[StyleTake] | None = None) -> dict[str, Any]:
    """Gait z-scores and pose MMD of the generated styles against the ``real`` takes (module docstring).

    Args:
        real: the real (validation) takes; styles with fewer than ``cfg.min_takes`` are left out.
        generate: runs a list of controls from the standing start (:func:`controller_generate`).
        joints: the joint roles in the positions of both; fps: frames per second of both.
        floor_takes: optional real training takes, scored against ``real`` the same way.

    Returns:
        a JSON-ready dict: ``real`` (per style: takes, contents, gait mean and std), ``generated`` (per
        style: gait mean, std, z-scores, pose MMD² to each real style, the nearest by MMD and by gait),
        ``own_style_nearest`` (count), ``gamma_per_m2``, and ``floor`` when ``floor_takes`` are given.
    """
    counts: dict[str, int] = {}
    for t in real:
        counts[t.style] = counts.get(t.style, 0) + 1
    takes = [t for t in real if counts[t.style] >= cfg.min_takes]
    if not takes:
        raise QualityError(f"style fidelity: no style has {cfg.min_takes} real takes of {list(cfg.contents)}")
    real_stats, real_pose = _group(takes, joints, fps, cfg)
    gamma = cfg.mmd_gamma if cfg.mmd_gamma is not None else pooled_gamma(real_pose, cfg.seed)
    clips = []
    for t in takes:
        clips.append(_generated(generate, t, joints, fps, cfg))
        log.debug("style fidelity: generated %s (%s)", t.name, t.style)
    gen_stats, gen_pose = _group(takes, joints, fps, cfg, clips)
    mmd = style_mmd(gen_pose, real_pose, gamma)
    out: dict[str, Any] = {"gamma_per_m2": round(float(gamma), 5), "real": {}, "generated": {}}
    for s, st in real_stats.items():
        mean, sd = _mean_std(st)
        contents = [t.content for t in takes if t.style == s]
        out["real"][s] = {"takes": len(st), "contents": {c: contents.count(c) for c in sorted(set(contents))},
                          "pose_frames": len(real_pose[s]), "mean": mean.as_dict(), "std": sd}
    for s, st in gen_stats.items():
        mean, sd = _mean_std(st)
        z = z_scores(mean, real_stats[s])
        finite = [abs(v) for v in z.values() if v is not None]
        gait_d = {r: float(np.mean([v**2 for v in z_scores(mean, ref).values() if v is not None]))
                  for r, ref in real_stats.items()}
        order = sorted(mmd[s], key=lambda r: mmd[s][r])
        out["generated"][s] = {
            "mean": mean.as_dict(), "std": sd, "z": z,
            "mean_abs_z": round(float(np.mean(finite)), 3) if finite else None,
            "max_abs_z": round(float(np.max(finite)), 3) if finite else None,
            "pose_mmd2": {r: round(v, 5) for r, v in mmd[s].items()},
            "nearest_by_pose_mmd": order[0], "own_rank_by_pose_mmd": order.index(s) + 1,
            "nearest_by_gait_z": min(gait_d, key=lambda r: gait_d[r]),
        }
    out["styles"] = len(gen_stats)
    out["own_style_nearest"] = sum(v["nearest_by_pose_mmd"] == s for s, v in out["generated"].items())
    out["own_style_nearest_by_gait_z"] = sum(v["nearest_by_gait_z"] == s for s, v in out["generated"].items())
    if floor_takes:
        out["floor"] = _floor(floor_takes, real_pose, gamma, joints, fps, cfg)
    return out


def controller_generate(generator: Any, layout: Any, norm: Any, character: Any, seed: int = 0,
                        style_speeds: bool = True,
                        style_mixing: Literal["labels", "outputs"] | None = None) -> GenerateFn:
    """A :data:`GenerateFn` driving the run-time controller (PyTorch network, ``seed`` for the latent draws,
    ``style_speeds``: each style at its own speed, else one speed for all; ``style_mixing``: the
    controller's :attr:`~artimo.policy.runtime.controller.ControllerConfig.style_mixing`, None: its
    default); positions in the layout's joint order (the character's state joints)."""
    from artimo.policy.runtime.controller import Controller, ControllerConfig, Rollout
    from artimo.policy.runtime.generate import TorchNetwork

    cc = ControllerConfig(seed=seed, style_speeds=style_speeds)
    if style_mixing is not None:
        cc = dataclasses.replace(cc, style_mixing=style_mixing)
    ctl = Controller(TorchNetwork(generator, seed=seed), layout, norm, character, cc)

    def run(controls: Sequence[Control]) -> np.ndarray:
        ctl.reset()
        poses = [ctl.pose(), *(ctl.step(c) for c in controls)]
        return Rollout(character, layout.fps, poses).array("positions")

    return run


def floor_takes(data: PreparedDataset, cfg: StyleFidelityConfig) -> list[StyleTake]:
    """The training takes of ``data`` for the floor of :func:`style_fidelity`."""
    return dataset_takes(data, TRAIN, cfg)
