"""``artimo train``: train a cGAN generator or the regression baseline on a prepared dataset.

Examples::

    artimo train --model transformer --data prepared/bandai.npz --out runs/transformer
    artimo train --model transformer --data prepared/bandai.npz --out runs/transformer --resume --epochs 120
    torchrun --nproc_per_node 2 -m artimo.cli train --model moe --data prepared/bandai.npz --out runs/moe
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

from artimo.config import load_config

__all__ = ["register", "run"]

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand."""
    from artimo.policy.models.kinds import MODEL_KINDS

    p = sub.add_parser("train", help="train a generator (cGAN) or the regression baseline",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", choices=MODEL_KINDS, help="generator to train (default transformer)")
    p.add_argument("--data", type=Path, help="prepared dataset .npz (from `artimo prepare`)")
    p.add_argument(
        "--out", type=Path, required=True, help="run folder: config.json, log.jsonl, curves.png, checkpoints/"
    )
    p.add_argument("--epochs", type=int, help="number of epochs (default 100; with --resume: the new total)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--batch-size", type=int, help="global batch size (default 128, 64 for moe)")
    p.add_argument("--lr-g", type=float, help="generator learning rate (default 1e-4)")
    p.add_argument("--lr-d", type=float, help="discriminator learning rate (default 1e-5)")
    p.add_argument("--recon-weight", type=float, help="weight of the reconstruction term (default 0: off)")
    p.add_argument("--recon-loss", choices=("l1", "mse"), help="reconstruction term kind (default l1)")
    p.add_argument("--recon-samples", type=int,
                   help="latents per condition for a best-of-K reconstruction term (default 1; >1 needs a latent)")
    p.add_argument("--latent-size", type=int,
                   help="transformer only: size of a latent fed to its dense layers (default 0: the paper's, none)")
    p.add_argument("--dropout", type=float,
                   help="transformer only: dropout before its dense layers (default 0.3, the paper's)")
    p.add_argument("--init-from", type=Path,
                   help="start the generator from this checkpoint's weights (fine-tuning; a latent starts at zero)")
    p.add_argument("--device", help="auto, cpu or cuda (default auto)")
    p.add_argument("--threads", type=int, help="torch CPU threads (default: torch's choice)")
    p.add_argument("--max-steps", type=int, help="cap on steps per epoch, for short runs (default: no cap)")
    p.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="torch.compile the models (default on: 1.1-1.5x faster transformer steps after a 10-40 s start)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build the TrainConfig from the arguments (or the run's saved config with --resume) and train."""
    from artimo.errors import ConfigError
    from artimo.policy.models.registry import ModelConfig
    from artimo.policy.training.train import TrainConfig, train

    overrides = {
        "epochs": args.epochs,
        "seed": args.seed,
        "lr_generator": args.lr_g,
        "lr_discriminator": args.lr_d,
        "recon_weight": args.recon_weight,
        "recon_loss": args.recon_loss,
        "recon_samples": args.recon_samples,
        "init_from": None if args.init_from is None else str(args.init_from),
        "device": args.device,
        "threads": args.threads,
        "max_steps_per_epoch": args.max_steps,
        "compile": args.compile,
    }
    saved = args.out / "config.json"
    if args.resume and saved.exists():
        config = load_config(TrainConfig, saved)
        if args.data is not None:
            config.data = str(args.data)
        if args.model is not None and args.model != config.model.kind:
            raise ConfigError(f"--model {args.model} differs from the run's {config.model.kind}; resume keeps it")
        if args.batch_size is not None and args.batch_size != config.batch_size:
            raise ConfigError(
                f"--batch-size {args.batch_size} differs from the run's {config.batch_size}; resume keeps it"
            )
    else:
        if args.data is None:
            raise ConfigError("--data is required (a prepared dataset .npz)")
        config = TrainConfig(data=str(args.data), model=ModelConfig(kind=args.model or "transformer"),
                             batch_size=args.batch_size or 0)
        if (args.latent_size is not None or args.dropout is not None) and config.model.kind != "transformer":
            raise ConfigError(f"--latent-size and --dropout apply to the transformer, not {config.model.kind}")
        t = config.model.transformer
        config.model.transformer = dataclasses.replace(
            t,
            latent_size=t.latent_size if args.latent_size is None else args.latent_size,
            dropout=t.dropout if args.dropout is None else args.dropout,
        )
    for key, value in overrides.items():
        if value is not None:
            setattr(config, key, value)
    config.__post_init__()
    history = train(config, args.out, resume=args.resume, progress=not args.no_progress)
    if history:
        log.info("trained %s to epoch %d; run folder %s", config.model.kind, history[-1]["epoch"], args.out)
    return 0
