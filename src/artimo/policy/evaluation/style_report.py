"""The style report of one model: fidelity per style and blending of mixes, on a prepared dataset's
validation takes (``artimo evaluate --quality`` and ``benchmarks/style_fidelity.py`` both call
:func:`style_report`, so their numbers are the same).

See :mod:`artimo.policy.evaluation.style_fidelity` (gait z-scores and pose MMD per style, the floor of
real training takes) and :mod:`artimo.policy.evaluation.style_mixing` (the 21 pairs at 25 / 50 / 75 %).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any, Literal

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

__all__ = ["StyleReportConfig", "style_report", "style_report_lines", "style_report_markdown"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class StyleReportConfig:
    """Settings of :func:`style_report`.

    Attributes:
        fidelity: the per-style measure; mixing: the pairs' measure.
        mixes: measure the mixes (21 pairs x 3 weights of 10 s walks for 7 styles).
        floor: also score the real training takes against the validation takes.
        seed: seed of the controller's latent draws.
        style_speeds: a full stick walks at the asked style's speed (the controller's default); False gives
            every style one speed (the controller before the per-style speeds: a baseline).
        style_mixing: how the controller mixes styles (``"labels"`` or ``"outputs"``,
            :attr:`~artimo.policy.runtime.controller.ControllerConfig.style_mixing`; None: its default).
    """

    fidelity: StyleFidelityConfig = dataclasses.field(default_factory=StyleFidelityConfig)
    mixing: MixingConfig = dataclasses.field(default_factory=MixingConfig)
    mixes: bool = True
    floor: bool = True
    seed: int = 0
    style_speeds: bool = True
    style_mixing: Literal["labels", "outputs"] | None = None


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
        ``{"config", "style_mixing", "fidelity", "mixing"}`` (JSON-ready; ``style_mixing`` the controller's
        mixing method in effect; ``mixing`` None when not measured).
    """
    cfg = cfg or StyleReportConfig()
    data.layout.check_compatible(layout, what="the style report's model")
    joints = GaitJoints.from_names(layout.joints, character.profile)
    generate = controller_generate(generator, layout, norm, character, cfg.seed, cfg.style_speeds, cfg.style_mixing)
    real = validation_takes(data, cfg.fidelity)
    log.info("style fidelity on %d validation takes", len(real))
    floor = floor_takes(data, cfg.fidelity) if cfg.floor else None
    fid = style_fidelity(real, generate, joints, layout.fps, cfg.fidelity, floor)
    mix = None
    if cfg.mixes:
        log.info("style mixing of %d styles", len(layout.styles))
        mix = style_mixing(generate, layout.styles, joints, layout.fps, cfg.mixing)
    from artimo.policy.runtime.controller_config import ControllerConfig

    mixing = cfg.style_mixing or ControllerConfig().style_mixing
    return {"config": config_to_dict(cfg), "style_mixing": mixing, "fidelity": fid, "mixing": mix}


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
        if "pairs_blending_all_five_noise_aware" in mix:
            lines.append(f"  with the noise floor as the least margin: {mix['pairs_blending_all_five_noise_aware']}/"
                         f"{mix['pair_count']}; " + ", ".join(f"{k} {v}" for k, v in
                                                             mix["pairs_blending_each_noise_aware"].items()))
    return lines


def _z(v: float | None) -> str:
    return "-" if v is None else f"{v:+.2f}"


def style_report_markdown(report: dict[str, Any]) -> str:
    """Markdown tables of :func:`style_report`'s result (or the reason it was skipped)."""
    if "skipped" in report:
        return f"Skipped: {report['skipped']}\n"
    fid = report["fidelity"]
    lines = [
        "| style | real takes | z speed | z cadence | z stride | z arm swing | z trunk lean | nearest real (pose MMD) "
        "| MMD² own | MMD² nearest other | nearest (gait z) |",
        "|---" * 11 + "|",
    ]
    for s, g in fid["generated"].items():
        other = min(v for r, v in g["pose_mmd2"].items() if r != s) if len(g["pose_mmd2"]) > 1 else float("nan")
        zs = " | ".join(_z(v) for v in g["z"].values())
        lines.append(f"| {s} | {fid['real'][s]['takes']} | {zs} | {g['nearest_by_pose_mmd']} | "
                     f"{g['pose_mmd2'][s]:.4f} | {other:.4f} | {g['nearest_by_gait_z']} |")
    lines.append("")
    n = fid["styles"]
    floor = f" Real training takes: {fid['floor']['own_style_nearest']}/{n}." if "floor" in fid else ""
    lines.append(f"Own real style nearest by pose MMD: {fid['own_style_nearest']}/{n} (by gait z: "
                 f"{fid['own_style_nearest_by_gait_z']}/{n}; kernel gamma {fid['gamma_per_m2']} 1/m²).{floor}")
    mix = report.get("mixing")
    if mix:
        lines.append(f"Style mixes (25/50/75 %) blending all five statistics: {mix['pairs_blending_all_five']}/"
                     f"{mix['pair_count']} pairs; per statistic: "
                     + ", ".join(f"{k} {v}" for k, v in mix["pairs_blending_each"].items()) + ".")
        if "pairs_blending_all_five_noise_aware" in mix:
            floor = ", ".join(f"{k} {v:g}" for k, v in mix["noise_floor"].items())
            lines.append(f"With the margin at least the measure's noise floor ({floor}): "
                         f"{mix['pairs_blending_all_five_noise_aware']}/{mix['pair_count']} pairs; per statistic: "
                         + ", ".join(f"{k} {v}" for k, v in mix["pairs_blending_each_noise_aware"].items()) + ".")
    return "\n".join(lines) + "\n"
