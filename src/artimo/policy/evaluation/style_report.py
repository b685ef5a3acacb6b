"""The style report of one model: fidelity per style and blending of mixes, on a prepared dataset's
validation takes (``artimo evaluate --quality`` and ``benchmarks/style_fidelity.py`` both call
:func:`style_report`, so their numbers are the same).

See :mod:`artimo.policy.evaluation.style_fidelity` (gait z-scores and pose MMD per style, the floor of
real training takes) and :mod:`artimo.policy.evaluation.style_mixing` (the 21 pairs at 25 / 50 / 75 %).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

from artimo.config import config_to_dict
from artimo.policy.data.dataset import PreparedDataset
from artimo.policy.evaluation.gait_stats import GaitJoints
from artimo.policy.evaluation.style_fidelity import (
    StyleFidelityConfig,
    controller_generate,
    floor_takes,
    style_fidelity,
    validation_takes,
)
from artimo.policy.evaluation.style_mixing import MixingConfig, style_mixing

__all__ = ["StyleReportConfig", "style_report", "style_report_lines"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class StyleReportConfig:
    """Settings of :func:`style_report`.

    Attributes:
        fidelity: the per-style measure; mixing: the pairs' measure.
        mixes: measure the mixes (21 pairs x 3 weights of 10 s walks for 7 styles).
        floor: also score the real training takes against the validation takes.
        seed: seed of the controller's latent draws.
    """

    fidelity: StyleFidelityConfig = dataclasses.field(default_factory=StyleFidelityConfig)
    mixing: MixingConfig = dataclasses.field(default_factory=MixingConfig)
    mixes: bool = True
    floor: bool = True
    seed: int = 0


def style_report(
    generator: Any, layout: Any, norm: Any, character: Any, data: PreparedDataset,
    cfg: StyleReportConfig | None = None,
) -> dict[str, Any]:
    """Style fidelity (and, with ``cfg.mixes``, style mixing) of a generator driven by the run-time
    controller on ``character``, against the validation takes of ``data``.

    Args:
        generator, layout, norm: from :func:`artimo.policy.models.checkpoint.load_generator`.
        character: the skeleton and start pose (:func:`artimo.policy.runtime.character.read_character`).
        data: the prepared dataset the model trained on (its validation split is the reference).
        cfg: the settings (default :class:`StyleReportConfig`).

    Returns:
        ``{"config", "fidelity", "mixing"}`` (JSON-ready; ``mixing`` None when not measured).
    """
    cfg = cfg or StyleReportConfig()
    data.layout.check_compatible(layout, what="the style report's model")
    joints = GaitJoints.from_names(layout.joints, character.profile)
    generate = controller_generate(generator, layout, norm, character, cfg.seed)
    real = validation_takes(data, cfg.fidelity)
    log.info("style fidelity on %d validation takes", len(real))
    floor = floor_takes(data, cfg.fidelity) if cfg.floor else None
    fid = style_fidelity(real, generate, joints, layout.fps, cfg.fidelity, floor)
    mix = None
    if cfg.mixes:
        log.info("style mixing of %d styles", len(layout.styles))
        mix = style_mixing(generate, layout.styles, joints, layout.fps, cfg.mixing)
    return {"config": config_to_dict(cfg), "fidelity": fid, "mixing": mix}


def style_report_lines(report: dict[str, Any]) -> list[str]:
    """A short plain-text summary of :func:`style_report`'s result (the CLI prints it)."""
    fid = report["fidelity"]
    lines = [f"style fidelity: own real style nearest by pose MMD {fid['own_style_nearest']}/{fid['styles']}"
             f" (by gait z {fid['own_style_nearest_by_gait_z']}/{fid['styles']})"
             + (f"; real training takes {fid['floor']['own_style_nearest']}/{fid['styles']}" if "floor" in fid else "")]
    for s, g in fid["generated"].items():
        z = ", ".join(f"{k.split('_')[0]} {v:+.2f}" if v is not None else f"{k.split('_')[0]} -"
                      for k, v in g["z"].items())
        lines.append(f"  {s}: z {z}; nearest {g['nearest_by_pose_mmd']} (own rank {g['own_rank_by_pose_mmd']})")
    mix = report.get("mixing")
    if mix:
        lines.append(f"style mixing: {mix['pairs_blending_all_five']}/{mix['pair_count']} pairs blend all five; "
                     + ", ".join(f"{k} {v}" for k, v in mix["pairs_blending_each"].items()))
    return lines
