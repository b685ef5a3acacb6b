"""``artimo generate``: drive the generator with a control script and write the clip as BVH.

Examples::

    artimo generate --out clips/tour.bvh                       # shipped model, shipped script
    artimo generate --control my_script.json --out clip.bvh --checkpoint runs/transformer --seed 3
    artimo generate --out clip.bvh --checkpoint runs/moe --character take.bvh --backend onnx
    artimo generate --control a.json --control b.json --control c.json --out crowd.bvh   # 3 characters

With several --control scripts, one character per script is advanced by one batched call of the
controller frame graph per frame (docs/onnx-controller.md), each with its own script, styles and
seed (--seed + i), and character i is written to ``<out>_<i>.bvh`` (with its config and metrics).

Beside ``clip.bvh`` it writes ``clip.config.json`` (the resolved GenerateConfig) and
``clip.metrics.json`` (frames, distance, speed, foot skating of the written file, the measure of
``artimo record``). A script of D seconds gives round(D * 30) + 1 frames (frames are instants: N frames
last (N - 1) / 30 s).

The control-script format (every key, its units, worked examples) is described in
docs/control-scripts.md; the JSON Schema editors can check scripts with is shipped as
artimo/data/control_script.schema.json.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from artimo.cli.bvh_options import add_rotation_order, add_units, add_up_axis, units_scale

__all__ = ["register", "run"]

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``generate`` subcommand."""
    p = sub.add_parser("generate", help="generate a clip from a control script (BVH)")
    p.add_argument("--control", type=Path, action="append",
                   help="control script JSON, format in docs/control-scripts.md (default: the one shipped with "
                   "artimo); give it several times for several characters (one clip each)")
    p.add_argument("--out", type=Path, required=True, help="the BVH file to write")
    p.add_argument("--checkpoint", type=Path, help="checkpoint file or run folder (default: the shipped model)")
    p.add_argument("--character", type=Path, help="BVH whose skeleton and first frame start the rollout "
                   "(default: the character stored in the checkpoint)")
    p.add_argument("--profile", help="skeleton profile of --character (default: detected)")
    p.add_argument("--seed", type=int, default=0, help="seed of the latent draws of latent models (default 0)")
    p.add_argument("--deterministic", action="store_true", help="latent models use z = 0 instead of sampling")
    p.add_argument("--variation", type=float, default=1.0,
                   help="scale of the latent draws of latent models, z ~ N(0, variation^2) (default 1)")
    p.add_argument("--latent-hold", action="store_true",
                   help="latent models: draw the latent once and hold it for the clip (default: a draw a frame)")
    p.add_argument(
        "--backend",
        choices=("onnx", "onnx-int8", "torch"),
        default="onnx",
        help="inference engine (default onnx: onnxruntime float32; onnx-int8: int8 weights, faster, not exact, "
        "the same on every CPU)",
    )
    p.add_argument("--threads", type=int, default=1, help="inference threads (default 1, the real-time setting)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_up_axis(p, "--character")
    add_units(p)
    add_rotation_order(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate, then write the BVH, its config and its metrics atomically."""
    import dataclasses

    import torch
    from tqdm import tqdm

    from artimo.atomic import atomic_write_json
    from artimo.cli.preflight import check_model, check_writable, load_script
    from artimo.config import save_config
    from artimo.control.script import default_control_script
    from artimo.motion import BVHConfig, write_bvh
    from artimo.policy.evaluation.rollout_metrics import clip_metrics
    from artimo.policy.runtime.controller import ControllerConfig
    from artimo.policy.runtime.generate import GenerateConfig, generate

    check_writable(args.out, folder=False)
    if args.control and len(args.control) > 1:
        return _crowd(args)
    args.control = args.control[0] if args.control else None
    script = load_script(args.control)
    if args.character is not None and not args.character.is_file():
        from artimo.errors import ControlError

        raise ControlError(f"--character {args.character}: no such file")
    check_model(args.checkpoint, script)
    torch.set_num_threads(max(1, args.threads))
    control = args.control or default_control_script()
    config = GenerateConfig(
        control=str(control),
        checkpoint=None if args.checkpoint is None else str(args.checkpoint),
        character=None if args.character is None else str(args.character),
        profile=args.profile,
        up_axis=args.up_axis,
        backend=args.backend,
        controller=dataclasses.replace(ControllerConfig(), seed=args.seed, stochastic=not args.deterministic,
                                       variation=args.variation, latent_hold=args.latent_hold),
    )
    frames = script.num_steps(30.0)
    with tqdm(total=frames, unit="frame", disable=args.no_progress, desc="generate") as bar:
        rollout = generate(config, progress=lambda i: bar.update(1))
    out = args.out
    write_bvh(out, rollout.motion(), BVHConfig(scale=units_scale(args.units), rotation_order=args.rotation_order))
    save_config(out.with_suffix(".config.json"), config)
    metrics = clip_metrics(rollout)
    atomic_write_json(out.with_suffix(".metrics.json"), metrics)
    log.info("wrote %s (%d frames, %.1f m travelled, foot skating %.2f mm/frame, the measure of artimo record)",
             out, metrics["frames"], metrics["distance_m"], metrics["skating_mm_per_frame"])
    return 0


def _crowd(args: argparse.Namespace) -> int:
    """Several scripts, one character each, advanced together; ``<out>_<i>.bvh`` per character."""
    import dataclasses

    import torch
    from tqdm import tqdm

    from artimo.atomic import atomic_write_json
    from artimo.cli.preflight import check_model, load_script
    from artimo.config import save_config
    from artimo.motion import BVHConfig, write_bvh
    from artimo.policy.evaluation.rollout_metrics import clip_metrics
    from artimo.policy.runtime.controller import ControllerConfig
    from artimo.policy.runtime.crowd import load_crowd
    from artimo.policy.runtime.generate import GenerateConfig

    scripts = [load_script(c) for c in args.control]
    for script in scripts:
        check_model(args.checkpoint, script)
    if args.character is not None and not args.character.is_file():
        from artimo.errors import ControlError

        raise ControlError(f"--character {args.character}: no such file")
    torch.set_num_threads(max(1, args.threads))
    base = GenerateConfig(
        checkpoint=None if args.checkpoint is None else str(args.checkpoint),
        character=None if args.character is None else str(args.character),
        profile=args.profile, up_axis=args.up_axis, backend=args.backend,
        controller=dataclasses.replace(ControllerConfig(), seed=args.seed, stochastic=not args.deterministic,
                                       variation=args.variation, latent_hold=args.latent_hold),
    )
    seeds = [args.seed + i for i in range(len(scripts))]
    crowd = load_crowd(base, len(scripts), seeds, threads=max(1, args.threads))
    frames = max(s.num_steps(crowd.controller.fps) for s in scripts)
    with tqdm(total=frames, unit="frame", disable=args.no_progress, desc=f"generate x{len(scripts)}") as bar:
        rollouts = crowd.run(scripts, progress=lambda i: bar.update(1))
    bvh = BVHConfig(scale=units_scale(args.units), rotation_order=args.rotation_order)
    for i, (rollout, control, seed) in enumerate(zip(rollouts, args.control, seeds, strict=True)):
        out = args.out.with_name(f"{args.out.stem}_{i}{args.out.suffix or '.bvh'}")
        write_bvh(out, rollout.motion(), bvh)
        cfg = dataclasses.replace(base, control=str(control),
                                  controller=dataclasses.replace(base.controller, seed=seed))
        save_config(out.with_suffix(".config.json"), cfg)
        metrics = clip_metrics(rollout)
        atomic_write_json(out.with_suffix(".metrics.json"), metrics)
        log.info("wrote %s (%s: %d frames, %.1f m travelled)", out, control, metrics["frames"], metrics["distance_m"])
    return 0
