"""What the paper's metrics miss, per model: quality of whole clips, diversity, style recognisability.

For a generator (normally a run's final checkpoint) and the same validation takes for every model
(:func:`artimo.policy.evaluation.rollout.select_takes`), this measures on clips from
:mod:`artimo.policy.evaluation.rollout` (teacher-forced until the controller's rollouts exist):

- per clip :func:`artimo.policy.evaluation.motion_quality.quality_summary` (foot skating in mm/frame with
  height-and-speed contacts, jitter, bone-length error on the bone tree inferred from the real
  clip, drift and collapse), averaged over clips; the real clips give the reference values;
- diversity across seeds for the same condition (:func:`seed_diversity`);
- style: a :class:`StyleClassifier` trained on real windows scores each clip with every style
  requested in turn (accuracy per requested style), and 50/50 mixes of style pairs (its mean output).
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
from typing import Any

import numpy as np

from artimo.policy.data.dataset import PreparedDataset
from artimo.policy.evaluation.motion_quality import bone_lengths, quality_summary, rigid_parents, seed_diversity
from artimo.policy.evaluation.rollout import Clip, ClipConfig, real_clip, select_takes, teacher_forced_clip
from artimo.policy.evaluation.style_classifier import StyleClassifier

__all__ = ["QualityConfig", "model_quality", "quality_markdown", "real_quality", "write_quality_report"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class QualityConfig:
    """Settings of the clip measures.

    Attributes:
        clips: which clips (takes, length, seeds).
        style_requests: request every style on every clip (costs clips x styles generator passes).
        mix_pairs: number of style pairs mixed 50/50 on the first clip.
        mode: how clips are made; only ``"teacher-forced"`` exists until the controller lands.
    """

    clips: ClipConfig = dataclasses.field(default_factory=ClipConfig)
    style_requests: bool = True
    mix_pairs: int = 3
    mode: str = "teacher-forced"


def _contact_joints(data: PreparedDataset) -> list[int]:
    joints = list(data.layout.joints)
    return [joints.index(s) for s in data.layout.contact_sensors if s in joints]


def _mean_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"clips": len(rows)}
    verdicts = [r["verdict"] for r in rows]
    out["verdicts"] = {v: verdicts.count(v) for v in sorted(set(verdicts))}
    for k in rows[0]:
        vals = [r[k] for r in rows if isinstance(r.get(k), (int, float)) and k != "first_bad_frame"]
        if vals and k != "first_bad_frame":
            out[k] = float(np.nanmean(vals))
    return out


def _summaries(clips: list[Clip], refs: list[Clip], data: PreparedDataset) -> list[dict[str, Any]]:
    fps, cj = data.layout.fps, _contact_joints(data)
    out = []
    for clip, ref in zip(clips, refs, strict=True):
        parents = rigid_parents(ref.positions)
        lengths = bone_lengths(ref.positions, parents).mean(0)
        out.append(quality_summary(clip.positions, parents, cj, fps, reference_lengths=lengths))
    return out


def real_quality(data: PreparedDataset, cfg: QualityConfig, clf: StyleClassifier | None = None) -> dict[str, Any]:
    """The reference: the same measures on the real clips (style accuracy: the classifier's ceiling)."""
    refs = [real_clip(data, r) for r in select_takes(data, cfg.clips)]
    out: dict[str, Any] = {"takes": [c.take for c in refs], "frames": [len(c.rows) for c in refs]}
    out["quality"] = _mean_summary(_summaries(refs, refs, data))
    if clf is not None:
        acc: dict[str, list[float]] = {}
        for c in refs:
            acc.setdefault(c.style, []).append(clf.accuracy(c.pose, c.style))
        out["style_accuracy"] = {s: float(np.mean(v)) for s, v in acc.items()}
    return out


def model_quality(
    generator: Any,
    norm: Any,
    data: PreparedDataset,
    cfg: QualityConfig,
    clf: StyleClassifier | None = None,
    predict_cfg: Any = None,
) -> dict[str, Any]:
    """The clip measures for one generator (see the module docstring)."""
    takes = select_takes(data, cfg.clips)
    refs = [real_clip(data, r) for r in takes]
    seeds = [[teacher_forced_clip(generator, norm, data, r, seed=s, predict_cfg=predict_cfg)
              for s in range(cfg.clips.seeds)] for r in takes]
    out: dict[str, Any] = {"mode": cfg.mode, "takes": [c.take for c in refs]}
    out["quality"] = _mean_summary(_summaries([s[0] for s in seeds], refs, data))
    if cfg.clips.seeds >= 2:
        div = [seed_diversity(np.stack([c.positions for c in s]), fps=data.layout.fps) for s in seeds]
        out["seed_diversity"] = {k: float(np.mean([d[k] for d in div])) for k in div[0]}
    if clf is None:
        return out
    styles = data.layout.styles
    own: dict[str, list[float]] = {}
    for s in seeds:
        own.setdefault(s[0].style, []).append(clf.accuracy(s[0].pose, s[0].style))
    out["style_accuracy_own"] = {k: float(np.mean(v)) for k, v in own.items()}
    if cfg.style_requests:
        req: dict[str, list[float]] = {s: [] for s in styles}
        for r in takes:
            for i, style in enumerate(styles):
                w = np.zeros(len(styles))
                w[i] = 1.0
                clip = teacher_forced_clip(generator, norm, data, r, style_weights=w, predict_cfg=predict_cfg)
                req[style].append(clf.accuracy(clip.pose, style))
        out["style_accuracy_requested"] = {s: float(np.mean(v)) for s, v in req.items()}
    mixes = {}
    for a, b in list(itertools.combinations(range(len(styles)), 2))[: cfg.mix_pairs]:
        w = np.zeros(len(styles))
        w[a] = w[b] = 0.5
        clip = teacher_forced_clip(generator, norm, data, takes[0], style_weights=w, predict_cfg=predict_cfg)
        probs = clf.classify(clip.pose)
        mixes[clip.style] = {k: round(v, 4) for k, v in sorted(probs.items(), key=lambda kv: -kv[1])[:3]}
    out["style_mix_output_top3"] = mixes
    return out


_ROWS = [
    ("foot_skating_mm_per_frame", "foot skating (mm/frame in contact)"),
    ("contact_fraction", "contact fraction"),
    ("jitter_acceleration", "mean joint acceleration (m/s²)"),
    ("jitter_jerk", "mean joint jerk (m/s³)"),
    ("bone_mean_mm", "bone-length error, mean (mm)"),
    ("bone_max_mm", "bone-length error, max (mm)"),
    ("max_extent_m", "largest joint distance from the hips (m)"),
    ("frozen_fraction", "frozen windows (fraction)"),
    ("extent_drift", "body-extent drift (last/first - 1)"),
]


def quality_markdown(real: dict[str, Any], models: dict[str, dict[str, Any]]) -> str:
    """A Markdown table: real clips and every model, one row per measure."""
    names = list(models)
    lines = ["| measure | real | " + " | ".join(names) + " |", "|---" * (len(names) + 2) + "|"]

    def fmt(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, (int, float)) else "-"

    for key, label in _ROWS:
        vals = [real["quality"].get(key)] + [models[n]["quality"].get(key) for n in names]
        lines.append(f"| {label} | " + " | ".join(fmt(v) for v in vals) + " |")
    lines.append("| collapse verdicts | " + " | ".join(
        str(d["quality"]["verdicts"]) for d in [real, *models.values()]) + " |")
    lines.append("| seed diversity, pose (m) | - | " + " | ".join(
        fmt(models[n].get("seed_diversity", {}).get("pose_m")) for n in names) + " |")
    lines.append("| seed diversity, root (m) | - | " + " | ".join(
        fmt(models[n].get("seed_diversity", {}).get("root_m")) for n in names) + " |")
    own = sorted({s for d in models.values() for s in d.get("style_accuracy_own", {})})
    for s in own:
        vals = [real.get("style_accuracy", {}).get(s)] + [models[n].get("style_accuracy_own", {}).get(s) for n in names]
        lines.append(f"| style accuracy, take's own style {s} | " + " | ".join(fmt(v) for v in vals) + " |")
    styles = sorted({s for d in models.values() for s in d.get("style_accuracy_requested", {})})
    for s in styles:
        vals = [real.get("style_accuracy", {}).get(s)] + [
            models[n].get("style_accuracy_requested", {}).get(s) for n in names]
        lines.append(f"| style accuracy, requested {s} | " + " | ".join(fmt(v) for v in vals) + " |")
    return "\n".join(lines) + "\n"


def write_quality_report(
    runs: list[tuple[str, Any, Any]],
    data: PreparedDataset,
    cfg: QualityConfig,
    out_dir: Any,
    clf: StyleClassifier | None = None,
    predict_cfg: Any = None,
    style_reports: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Measure the real clips and every ``(label, generator, norm)``; write ``quality.{md,json}``.

    ``style_reports``: per label, :func:`artimo.policy.evaluation.style_report.style_report`'s result (or
    ``{"skipped": reason}``), written under ``style_fidelity`` and as a section of the Markdown.
    """
    from pathlib import Path

    from artimo.atomic import atomic_write_json, atomic_write_text
    from artimo.config import config_to_dict

    out = Path(out_dir)
    real = real_quality(data, cfg, clf)
    models = {}
    for label, generator, norm in runs:
        log.info("clip quality of %s", label)
        models[label] = model_quality(generator, norm, data, cfg, clf, predict_cfg)
    result = {"config": config_to_dict(cfg), "real": real, "models": models}
    if clf is not None:
        result["style_classifier"] = clf.report
    md = quality_markdown(real, models)
    if style_reports:
        from artimo.policy.evaluation.style_report import style_report_markdown

        result["style_fidelity"] = style_reports
        for label, rep in style_reports.items():
            md += f"\n## Style fidelity: {label}\n\n" + style_report_markdown(rep)
    atomic_write_json(out / "quality.json", result)
    atomic_write_text(out / "quality.md", md)
    return result


def rollout_quality(
    generator: Any,
    norm: Any,
    layout: Any,
    character: Any,
    seconds: float,
    styles: tuple[str, ...] = ("normal",),
    seeds: int = 2,
    clf: StyleClassifier | None = None,
) -> dict[str, Any]:
    """Autoregressive controller rollouts (walk forward, one style held) and their measures.

    For each style: ``seeds`` rollouts of ``seconds``; quality of the first, seed diversity over
    all, the style classifier's accuracy for the requested style. Bone lengths cannot drift here
    (the controller rebuilds positions by forward kinematics from the skeleton's bones).
    """
    from artimo.policy.evaluation.rollout import controller_clip

    js = list(character.state_joints())
    parents = tuple(
        -1 if character.skeleton.parents[j] not in js else js.index(character.skeleton.parents[j]) for j in js
    )
    cj = [list(layout.joints).index(s) for s in layout.contact_sensors]
    out: dict[str, Any] = {"mode": "autoregressive controller", "seconds": seconds, "styles": {}}
    for style in styles:
        clips = [
            controller_clip(generator, layout, norm, character, {style: 1.0}, seconds, seed=s) for s in range(seeds)
        ]
        first, _ = clips[0]
        res: dict[str, Any] = {"frames_reached": [r for _, r in clips]}
        res["quality"] = quality_summary(first.positions, parents, cj, layout.fps) if len(first.positions) >= 4 else {}
        n = min(len(c.positions) for c, _ in clips)
        if seeds >= 2 and n > layout.fps:
            res["seed_diversity"] = seed_diversity(np.stack([c.positions[:n] for c, _ in clips]), fps=layout.fps)
        if clf is not None and len(first.pose) >= clf.cfg.window_s * layout.fps:
            res["style_accuracy"] = clf.accuracy(first.pose, style)
            res["style_output_top3"] = dict(sorted(clf.classify(first.pose).items(), key=lambda kv: -kv[1])[:3])
        out["styles"][style] = res
        log.info("rollout %s: %s", style, res.get("quality", {}).get("verdict"))
    return out
