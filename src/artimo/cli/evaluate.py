"""``artimo evaluate RUN_DIR [RUN_DIR ...] --data DATASET.npz --out REPORT_DIR``.

Scores every checkpoint of each run with the paper's metrics (MMD², MiVo, DTW, L2) on a fixed
validation subset and writes Figure 6, Figure A1 and Table 1 (Markdown and JSON) to REPORT_DIR.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``evaluate`` subcommand."""
    p = subparsers.add_parser("evaluate", help="score training runs per epoch: Figure 6, Figure A1, Table 1")
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR", help="run folders written by `artimo train`")
    p.add_argument("--data", type=Path, required=True, help="the prepared dataset (.npz) the runs trained on")
    p.add_argument("--out", type=Path, required=True, help="report folder (created)")
    p.add_argument("--split", choices=["validation", "train"], default="validation",
                   help="which part of the dataset the conditions are drawn from")
    p.add_argument("--max-samples", type=int, default=4000, help="conditions scored per checkpoint (default 4000)")
    p.add_argument("--every", type=int, default=1, help="evaluate every n-th checkpoint (the last always)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the scored subset of conditions and of the generators' noise")
    p.add_argument("--table-epoch", type=int, default=0,
                   help="epoch Table 1 reports for every run (default: each run's last)")
    p.add_argument("--batch-size", type=int, default=1024,
                   help="conditions per generator call (memory and speed)")
    p.add_argument("--mmd-gamma", type=float, default=None, help="kernel parameter (default: median heuristic)")
    p.add_argument("--dropout", action="store_true", help="keep dropout active when predicting")
    p.add_argument("--latent", choices=["sample", "zero"], default="sample",
                   help="latent models: sample z ~ N(0, 1) (default) or use the mean latent z = 0")
    q = p.add_argument_group("clip quality (what the paper's metrics miss), on each run's last checkpoint")
    q.add_argument(
        "--quality", action="store_true", help="measure clips: skating, jitter, bones, collapse, diversity, style"
    )
    q.add_argument("--clips", type=int, default=7, help="validation takes to make clips from")
    q.add_argument("--clip-seconds", type=float, default=60.0, help="clip length cap, seconds")
    q.add_argument("--seeds", type=int, default=3, help="generator seeds per clip (diversity)")
    q.add_argument("--style-classifier", type=Path, default=None,
                   help="a saved style classifier (default: train one on --data, saved to REPORT_DIR)")
    q.add_argument("--no-style-requests", action="store_true", help="skip requesting every style on every clip")
    q.add_argument("--no-style-fidelity", action="store_true",
                   help="skip the style fidelity (gait z-scores and pose MMD per style, controller rollouts of the "
                        "validation takes' commands)")
    q.add_argument("--no-style-mixes", action="store_true",
                   help="skip the style mixes (every style pair at 25/50/75 %%: 63 walks of 10 s for 7 styles)")
    p.set_defaults(func=run)


def _command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this report (every option spelled out)."""
    parts = ["artimo", "evaluate", *map(str, args.runs), "--data", str(args.data), "--out", str(args.out)]
    parts += ["--split", args.split, "--max-samples", str(args.max_samples), "--every", str(args.every)]
    parts += ["--seed", str(args.seed), "--batch-size", str(args.batch_size)]
    if args.table_epoch:
        parts += ["--table-epoch", str(args.table_epoch)]
    if args.mmd_gamma is not None:
        parts += ["--mmd-gamma", repr(args.mmd_gamma)]
    if args.dropout:
        parts.append("--dropout")
    parts += ["--latent", args.latent]
    if args.quality:
        parts += ["--quality", "--clips", str(args.clips), "--clip-seconds", repr(args.clip_seconds)]
        parts += ["--seeds", str(args.seeds)]
        if args.style_classifier is not None:
            parts += ["--style-classifier", str(args.style_classifier)]
        if args.no_style_requests:
            parts.append("--no-style-requests")
        if args.no_style_fidelity:
            parts.append("--no-style-fidelity")
        if args.no_style_mixes:
            parts.append("--no-style-mixes")
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    """Evaluate the runs and write the report; returns 0."""
    from tqdm import tqdm

    from artimo.config import save_config
    from artimo.policy.data.dataset import load_dataset
    from artimo.policy.evaluation.checkpoint_evaluation import EvalReference, EvaluateConfig, evaluate_run
    from artimo.policy.evaluation.report import write_report
    from artimo.policy.training.run_folder import select_checkpoints

    cfg = EvaluateConfig(
        split=args.split, max_samples=args.max_samples, seed=args.seed, batch_size=args.batch_size,
        every=args.every, mmd_gamma=args.mmd_gamma, dropout=args.dropout, latent=args.latent,
        table_epoch=args.table_epoch,
    )
    data = load_dataset(args.data)
    total = sum(len(select_checkpoints(r, cfg.every)) for r in args.runs)
    ref = EvalReference.build(data, cfg)
    results = []
    with tqdm(total=total, desc="evaluate", unit="ckpt") as bar:
        for run_dir in args.runs:
            results.append(evaluate_run(run_dir, ref, cfg, on_checkpoint=lambda _p: bar.update(1)))
    command = _command_line(args)
    written = write_report(results, ref, cfg, args.out, extra={"command": command, "data": str(args.data)})
    save_config(Path(args.out) / "config.json", cfg)
    if args.quality:
        written += _quality(args, data, cfg)
    for p in written:
        print(p)
    return 0


def _quality(args: argparse.Namespace, data, cfg) -> list[Path]:
    from artimo.policy.evaluation.clip_evaluation import QualityConfig, write_quality_report
    from artimo.policy.evaluation.rollout import ClipConfig
    from artimo.policy.evaluation.style_classifier import StyleClassifier
    from artimo.policy.models.checkpoint import load_generator
    from artimo.policy.training.run_folder import run_label, select_checkpoints

    out = Path(args.out)
    if args.style_classifier is not None:
        clf = StyleClassifier.load(args.style_classifier)
    else:
        clf = StyleClassifier.fit(data)
        clf.save(out / "style_classifier.safetensors")
    qcfg = QualityConfig(
        clips=ClipConfig(clips=args.clips, max_seconds=args.clip_seconds, seeds=args.seeds),
        style_requests=not args.no_style_requests,
    )
    runs, style = [], {}
    for run_dir in args.runs:
        epoch, path = select_checkpoints(run_dir, 1)[-1]
        generator, layout, norm = load_generator(path)
        data.layout.check_compatible(layout, what=f"checkpoint {path}")
        label = f"{run_label(run_dir)[0]} ep {epoch}"
        runs.append((label, generator, norm))
        if not args.no_style_fidelity:
            style[label] = _style(args, path, generator, layout, norm, data)
    write_quality_report(runs, data, qcfg, out, clf, cfg, style_reports=style or None)
    return [out / "quality.md", out / "quality.json"]


def _style(args: argparse.Namespace, path: Path, generator, layout, norm, data) -> dict:
    """The style report of one checkpoint (controller rollouts on one torch thread, the batch-1 setting), or
    ``{"skipped": reason}`` where no character fits the model."""
    import torch

    from artimo.errors import ArtimoError
    from artimo.policy.evaluation.style_report import StyleReportConfig, style_report, style_report_lines
    from artimo.policy.runtime.character import read_character
    from artimo.policy.runtime.generate import default_checkpoint

    character, why = None, "no character: the checkpoint stores none and the shipped model is missing"
    for source in (path, default_checkpoint()):
        try:
            ch = read_character(source) if Path(source).exists() else None
            if ch is not None:
                ch.check_layout(layout)
                missing = [n for n in (ch.profile.root, ch.profile.head, ch.profile.left_hand, ch.profile.right_hand,
                                       ch.profile.left_hip, ch.profile.right_hip, ch.profile.left_shoulder,
                                       ch.profile.right_shoulder) if n not in layout.joints]
                if missing:
                    raise ArtimoError(f"the model's joints lack {missing}")
                character = ch
                break
        except ArtimoError as exc:
            why = f"the character of {source} does not fit the model: {exc}"
    if character is None:
        print(f"style fidelity of {path} skipped: {why}")
        return {"skipped": why}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        report = style_report(generator, layout, norm, character, data,
                              StyleReportConfig(mixes=not args.no_style_mixes, seed=args.seed))
    finally:
        torch.set_num_threads(threads)
    print(f"{path}:")
    for line in style_report_lines(report):
        print(line)
    return report
