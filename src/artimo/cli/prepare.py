"""``artimo prepare DATA_DIR --out DATASET.npz``: motion capture -> the paper's training data.

``artimo prepare --describe [DATASET.npz | DATA_DIR]`` prints the channel layout (JSON) of a
dataset file, of a data folder with the given settings, or of the default settings on the Bandai
skeleton.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from artimo.cli.bvh_options import add_up_axis

__all__ = ["register", "run"]

#: The Bandai-Namco dataset 2 state joints and styles, for ``--describe`` without any data.
_BANDAI_JOINTS = (
    "Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
    "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
    "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
)  # fmt: skip
_BANDAI_STYLES = ("active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``prepare`` subcommand."""
    p = subparsers.add_parser("prepare", help="build the training dataset (X, Y, split, normalization, layout)")
    p.add_argument("data", nargs="?", type=Path, metavar="DATA_DIR",
                   help="motion folder (Bandai, 100STYLE, or any with --mapping); with --describe also a .npz")
    p.add_argument("--out", type=Path, help="output dataset (.npz); the resolved config goes beside it (.json)")
    p.add_argument("--describe", action="store_true", help="print the channel layout (JSON) and exit")
    p.add_argument("--styles", default="", help="comma-separated styles to keep (default: all)")
    p.add_argument("--mapping", type=Path, help="JSON file labelling takes of other data")
    p.add_argument("--profile", help="skeleton profile (bandai, 100style, cmu, cmu-mb; default: detect)")
    p.add_argument("--span", type=float, help="seconds from the first to the last of the 13 keys (default 1.0)")
    p.add_argument("--no-mirror", action="store_true", help="do not add mirrored copies")
    p.add_argument("--validation", type=float, help="fraction of each style's takes for validation (default 0.1)")
    p.add_argument("--seed", type=int, help="seed of the split (default 0)")
    p.add_argument("--workers", type=int, help="worker processes (default 2)")
    p.add_argument("--cache-dir", type=Path, help="per-take feature cache (default ~/.cache/artimo/features)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    add_up_axis(p, "the takes", default=None)
    p.add_argument("--config", type=Path, help="a PrepareConfig JSON (as written beside a dataset); flags override it")
    p.set_defaults(func=run)


def _config(args: argparse.Namespace):
    from artimo.config import load_config
    from artimo.policy.data.prepare import PrepareConfig

    cfg = load_config(PrepareConfig, args.config) if args.config else PrepareConfig()
    changes: dict = {}
    if args.styles:
        changes["styles"] = tuple(s.strip() for s in args.styles.split(",") if s.strip())
    if args.mapping:
        changes["mapping"] = args.mapping
    if args.profile:
        changes["profile"] = args.profile
    if args.no_mirror:
        changes["mirror"] = False
    if args.validation is not None:
        changes["validation_fraction"] = args.validation
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.workers is not None:
        changes["workers"] = args.workers
    if args.cache_dir:
        changes["cache_dir"] = args.cache_dir
    if args.no_cache:
        changes["use_cache"] = False
    if args.up_axis is not None:
        changes["bvh"] = dataclasses.replace(cfg.bvh, up_axis=args.up_axis)
    if args.span is not None:
        ts = dataclasses.replace(cfg.features.timeseries, span_s=args.span)
        changes["features"] = dataclasses.replace(cfg.features, timeseries=ts)
    return dataclasses.replace(cfg, **changes) if changes else cfg


def _describe(args: argparse.Namespace, cfg) -> str:
    from artimo.policy.data.features import build_layout

    if args.data is not None and args.data.suffix == ".npz":
        from artimo.policy.data.dataset import load_dataset

        layout = load_dataset(args.data).layout
    elif args.data is not None:
        from artimo.motion import detect_profile, get_profile
        from artimo.policy.data.labels import discover_takes
        from artimo.policy.data.prepare import _load_motion
        from artimo.policy.data.take_features import take_layout

        takes = discover_takes(args.data, cfg.styles or None, cfg.mapping)
        first = _load_motion(takes[0].path.read_bytes(), takes[0], cfg)
        profile = get_profile(cfg.profile) if cfg.profile else detect_profile(first.skeleton)
        layout = take_layout(first, profile, tuple(sorted({t.style for t in takes})), cfg.features)
    else:
        from artimo.motion import BANDAI

        styles = cfg.styles or _BANDAI_STYLES
        layout = build_layout(cfg.features, 30.0, _BANDAI_JOINTS, tuple(styles), BANDAI.contact_joints)
    return json.dumps(json.loads(layout.to_json()), indent=2)


def run(args: argparse.Namespace) -> int:
    """Prepare the dataset (or describe the layout); returns the exit code."""
    from artimo.errors import ConfigError

    cfg = _config(args)
    if args.describe:
        print(_describe(args, cfg))
        return 0
    if args.data is None or args.out is None:
        raise ConfigError("prepare: give DATA_DIR and --out DATASET.npz (or --describe)")
    from tqdm import tqdm

    from artimo.policy.data.prepare import prepare_dataset, write_prepared

    bar = tqdm(desc="prepare", unit="take")

    def start(n: int) -> None:
        bar.reset(total=n)

    def done(name: str, cached: bool) -> None:
        bar.set_postfix_str(("cached " if cached else "") + name[-32:], refresh=False)
        bar.update(1)

    try:
        ds, report = prepare_dataset(args.data, cfg, on_take=done, on_start=start)
    finally:
        bar.close()
    cfg_path = write_prepared(args.out, ds, cfg)
    n_val = int((ds.split == 1).sum())
    print(
        f"{args.out}: X {ds.x.shape}, Y {ds.y.shape}, {report.takes} takes ({report.frames} frames), "
        f"{len(ds.x) - n_val} train / {n_val} validation samples, {report.cache_hits} takes from the cache, "
        f"{report.timings['wall']:.1f} s; config {cfg_path}"
    )
    return 0
