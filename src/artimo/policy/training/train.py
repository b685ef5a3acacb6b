"""Training of the cGAN generators and of the regression baseline (paper §4.1).

``train(config, out_dir)`` runs the epochs of ``config`` on the prepared dataset ``config.data``
and writes the run folder::

    RUN_DIR/config.json                      the resolved TrainConfig
    RUN_DIR/log.jsonl                        one record per epoch (train and validation losses)
    RUN_DIR/curves.png                       training curves, redrawn after every epoch
    RUN_DIR/checkpoints/epoch_0001.safetensors

Determinism and exact resume: the data order of epoch e is a permutation drawn from
``numpy.random.default_rng([seed, e])``; latents and dropout use the global torch RNG, whose state
(with numpy's and Python's) is saved in every checkpoint. Validation runs in eval mode with its own
seeded generator, so it does not touch the training RNG. Resuming from epoch e's checkpoint therefore
reproduces the losses and weights of an uninterrupted run on CPU.
"""

from __future__ import annotations

import dataclasses
import logging
import random
import shutil
import time
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from artimo.atomic import atomic_path, atomic_write_text
from artimo.config import config_from_dict, config_to_dict, save_config
from artimo.errors import ArtimoError, CheckpointError, ConfigError
from artimo.policy.data.dataset import TRAIN, VALIDATION, PreparedDataset, load_dataset
from artimo.policy.models import checkpoint as ckpt_io
from artimo.policy.models.discriminator import Discriminator, DiscriminatorConfig
from artimo.policy.models.registry import ModelConfig, build_generator
from artimo.policy.training.distributed import (
    DistInfo,
    all_reduce_mean,
    barrier,
    init_distributed,
    shutdown,
    wrap_ddp,
)
from artimo.policy.training.steps import GANLosses, GANStep, RegressionStep, reconstruction

__all__ = ["TrainConfig", "TrainData", "plot_curves", "train"]

log = logging.getLogger(__name__)


@dataclasses.dataclass
class TrainConfig:
    """Everything a training run depends on (saved as ``RUN_DIR/config.json``).

    Attributes:
        data: the prepared dataset ``.npz``.
        model: the generator (``model.kind``) and its settings.
        discriminator: the discriminator's settings (unused by ``regression``).
        epochs: number of epochs (paper: 100).
        batch_size: global batch; 0 resolves to the paper's 128 (64 for MoE).
        lr_generator, lr_discriminator: Adam learning rates (paper: 1e-4 and 1e-5). Measured on the
            Bandai data (200 steps, pure BCE): with the paper's 1e-5 the discriminator falls behind and
            the generator's outputs run away (validation MSE in the thousands); 1e-4 for both, or a
            reconstruction term, keeps them in range. The paper's values stay the default.
        betas: Adam betas (PyTorch defaults; the paper names none).
        recon_weight: weight of the optional reconstruction term in the generator loss (0: off).
        recon_loss: its kind, ``l1`` (GANimator) or ``mse``.
        recon_samples: latents drawn per condition for a best-of-K reconstruction term (1: the plain
            term; > 1 needs a latent model: :class:`~artimo.policy.training.steps.GANStep`).
        init_from: a checkpoint whose generator weights start the run (fine-tuning); a model with a
            latent may start from one without (its latent inputs start at zero weight:
            :func:`~artimo.policy.models.checkpoint.widen_state`). The layouts must match.
        seed: seeds data order, initialisation, latents and dropout.
        device: ``auto``, ``cpu`` or ``cuda``.
        threads: torch intra-op threads (0: leave torch's default).
        max_steps_per_epoch: cap on steps per epoch (0: the whole training split), for short runs.
        validation_samples: validation samples evaluated per epoch (0: all).
        plot: redraw ``curves.png`` after each epoch.
        fused_adam: use PyTorch's fused Adam kernel (same update rule, about 3x faster on CPU).
        compile: ``torch.compile`` generator and discriminator for the training steps (costs 10-40 s
            of compilation at the start). Measured on this 2-core CPU (benchmarks/train_step.py):
            transformer GAN step 1.1-1.5x faster (the 2,000 samples/s goal is reached only compiled),
            hybrid 1.06x, MoE and LMNI about 1.0x. Ignored, with a warning, where it cannot run:
            several processes (DDP), or no C compiler on the PATH for the CPU backend.
    """

    data: str = ""
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    discriminator: DiscriminatorConfig = dataclasses.field(default_factory=DiscriminatorConfig)
    epochs: int = 100
    batch_size: int = 0
    lr_generator: float = 1e-4
    lr_discriminator: float = 1e-5
    betas: tuple[float, float] = (0.9, 0.999)
    recon_weight: float = 0.0
    recon_loss: Literal["l1", "mse"] = "l1"
    recon_samples: int = 1
    init_from: str = ""
    seed: int = 0
    device: str = "auto"
    threads: int = 0
    max_steps_per_epoch: int = 0
    validation_samples: int = 16384
    plot: bool = True
    fused_adam: bool = True
    compile: bool = True

    def __post_init__(self) -> None:
        if self.batch_size == 0:
            self.batch_size = 64 if self.model.kind == "moe" else 128
        if self.batch_size < 1 or self.epochs < 1:
            raise ConfigError(f"batch_size and epochs must be positive, got {self.batch_size} and {self.epochs}")
        if self.recon_weight < 0:
            raise ConfigError(f"recon_weight must be >= 0, got {self.recon_weight}")
        if self.recon_samples < 1:
            raise ConfigError(f"recon_samples must be >= 1, got {self.recon_samples}")

    @property
    def adversarial(self) -> bool:
        """True for the cGANs, False for the regression baseline."""
        return self.model.kind != "regression"


@dataclasses.dataclass
class TrainData:
    """Normalized float32 tensors of both splits, held in memory (the fast data path: no DataLoader)."""

    x: torch.Tensor
    y: torch.Tensor
    x_val: torch.Tensor
    y_val: torch.Tensor

    @classmethod
    def from_dataset(cls, ds: PreparedDataset, device: str = "cpu") -> TrainData:
        def part(split: int) -> tuple[torch.Tensor, torch.Tensor]:
            idx = ds.indices(split)
            x = torch.from_numpy(ds.norm.normalize_x(ds.x[idx])).to(device)
            y = torch.from_numpy(ds.norm.normalize_y(ds.y[idx])).to(device)
            return x.contiguous(), y.contiguous()

        x, y = part(TRAIN)
        x_val, y_val = part(VALIDATION)
        return cls(x, y, x_val, y_val)


def _init_from(config: TrainConfig, ds: PreparedDataset, g: nn.Module) -> None:
    """Start ``g`` from ``config.init_from``'s generator weights (layouts must match)."""
    path = Path(config.init_from)
    ck = ckpt_io.read_checkpoint(path)
    try:
        ds.layout.check_compatible(ck.layout)
    except ArtimoError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
    widened = ckpt_io.widen_state(g, ck.group("generator"), "generator", ck.path)
    log.info("generator initialised from %s (epoch %d); widened with zero weights: %s", ck.path, ck.epoch,
             widened or "none")


def _setup(config: TrainConfig, ds: PreparedDataset, info: DistInfo):
    g = build_generator(config.model, ds.layout)
    if config.recon_samples > 1 and g.latent_size == 0:
        raise ConfigError(f"recon_samples {config.recon_samples} needs a model with a latent; "
                          f"{config.model.kind} has latent_size 0")
    if config.init_from:
        _init_from(config, ds, g)
    g = g.to(info.device)
    opt_g = torch.optim.Adam(g.parameters(), lr=config.lr_generator, betas=config.betas, fused=config.fused_adam)
    d = opt_d = None
    if config.adversarial:
        d = Discriminator(config.discriminator, ds.layout).to(info.device)
        opt_d = torch.optim.Adam(
            d.parameters(), lr=config.lr_discriminator, betas=config.betas, fused=config.fused_adam
        )
    return g, d, opt_g, opt_d


@torch.no_grad()
def _can_compile(info: DistInfo) -> bool:
    """Whether ``torch.compile`` can run here (one process; a C compiler for the CPU code it emits)."""
    if info.distributed:
        log.warning("compile: not used with %d processes (DDP); training runs eager", info.world_size)
        return False
    if info.device == "cpu" and not any(shutil.which(c) for c in ("cc", "gcc", "clang")):
        log.warning("compile: no C compiler (cc, gcc or clang) on the PATH; training runs eager")
        return False
    return True


def _validate(config: TrainConfig, g, d, data: TrainData, epoch: int) -> dict[str, float]:
    """Validation losses in eval mode, with latents from a generator seeded by (seed, epoch)."""
    n = len(data.x_val) if config.validation_samples == 0 else min(len(data.x_val), config.validation_samples)
    if n == 0:
        return {}
    g.eval()
    if d is not None:
        d.eval()
    rng = torch.Generator(device=data.x_val.device).manual_seed(config.seed * 1000003 + epoch)
    sums = {k: 0.0 for k in ("val_mse", "val_loss_d", "val_loss_adv", "val_d_real", "val_d_fake")}
    bs = 1024
    for lo in range(0, n, bs):
        x, y = data.x_val[lo : lo + bs], data.y_val[lo : lo + bs]
        z = g.sample_latent(len(x), rng)
        y_hat = g(x, z)
        w = len(x) / n
        sums["val_mse"] += w * reconstruction("mse", y_hat, y).item()
        if d is not None:
            lr, lf = d(x, y), d(x, y_hat)
            bce = torch.nn.functional.binary_cross_entropy_with_logits
            sums["val_loss_d"] += w * (bce(lr, torch.ones_like(lr)) + bce(lf, torch.zeros_like(lf))).item()
            sums["val_loss_adv"] += w * bce(lf, torch.ones_like(lf)).item()
            sums["val_d_real"] += w * torch.sigmoid(lr).mean().item()
            sums["val_d_fake"] += w * torch.sigmoid(lf).mean().item()
    g.train()
    if d is not None:
        d.train()
    return sums if d is not None else {"val_mse": sums["val_mse"]}


def plot_curves(history: list[dict[str, Any]], path: Path, title: str = "") -> None:
    """Draw the per-epoch losses of ``history`` to the PNG ``path`` (atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in history]
    keys = [
        ("loss_g", "G"),
        ("loss_d", "D"),
        ("val_loss_adv", "G (val)"),
        ("val_loss_d", "D (val)"),
        ("loss_mse", "MSE"),
    ]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for key, label in keys:
        if history and key in history[0]:
            axes[0].plot(epochs, [r[key] for r in history], marker=".", label=label)
    axes[0].set(xlabel="epoch", ylabel="loss", title=f"{title} losses")
    axes[0].legend()
    if history and "val_mse" in history[0]:
        axes[1].plot(epochs, [r["val_mse"] for r in history], marker=".", color="k")
        axes[1].set_yscale("log")  # a run-away generator reaches thousands
    axes[1].set(xlabel="epoch", ylabel="MSE (normalized Y)", title="validation reconstruction error")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _write_log(out_dir: Path, history: list[dict[str, Any]]) -> None:
    import json

    atomic_write_text(out_dir / "log.jsonl", "".join(json.dumps(r) + "\n" for r in history))


def _resume(config: TrainConfig, out_dir: Path, ds: PreparedDataset, g, d, opt_g, opt_d):
    path = ckpt_io.latest_checkpoint(out_dir)
    if path is None:
        return 0, []
    ck = ckpt_io.read_checkpoint(path)
    try:
        ds.layout.check_compatible(ck.layout)
    except ArtimoError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
    saved = config_from_dict(TrainConfig, ck.config, where=f"{path}:config")
    same_model = config_to_dict(saved.model) == config_to_dict(config.model)
    if not same_model or config_to_dict(saved.discriminator) != config_to_dict(config.discriminator):
        raise CheckpointError(f"{path}: the checkpoint's model config differs from the requested one")
    ckpt_io.load_module_state(g, ck.group("generator"), "generator", path)
    ckpt_io.load_optimizer_state(opt_g, ck, "opt_g")
    if d is not None:
        ckpt_io.load_module_state(d, ck.group("discriminator"), "discriminator", path)
        ckpt_io.load_optimizer_state(opt_d, ck, "opt_d")
    ckpt_io.set_rng_state(ck)
    log.info("resuming %s after epoch %d", out_dir, ck.epoch)
    return ck.epoch, ck.history


def train(config: TrainConfig, out_dir: str | Path, *, resume: bool = False, dataset: PreparedDataset | None = None,
          progress: bool = True) -> list[dict[str, Any]]:
    """Train ``config.model.kind`` and write the run folder ``out_dir``; returns the per-epoch history.

    Args:
        config: the resolved config (``config.data`` is read unless ``dataset`` is given).
        out_dir: the run folder.
        resume: continue from the latest checkpoint in ``out_dir`` (required if it has one).
        dataset: an already loaded dataset (tests, notebooks).
        progress: show a tqdm bar per epoch (rank 0 only).
    """
    out_dir = Path(out_dir)
    info = init_distributed(config.device)
    try:
        return _train(config, out_dir, resume, dataset, progress, info)
    finally:
        shutdown(info)


def _train(config, out_dir, resume, dataset, progress, info: DistInfo) -> list[dict[str, Any]]:
    if config.threads:
        torch.set_num_threads(config.threads)
    if not resume and ckpt_io.latest_checkpoint(out_dir) is not None:
        raise ConfigError(f"{out_dir} already holds checkpoints: pass resume (--resume) or choose another folder")
    if config.batch_size % info.world_size:
        raise ConfigError(f"batch_size {config.batch_size} is not divisible by the {info.world_size} processes")
    ds = dataset if dataset is not None else load_dataset(config.data)
    data = TrainData.from_dataset(ds, info.device)
    torch.manual_seed(config.seed)
    np.random.seed(config.seed % 2**32)
    random.seed(config.seed)
    g, d, opt_g, opt_d = _setup(config, ds, info)
    start, history = _resume(config, out_dir, ds, g, d, opt_g, opt_d) if resume else (0, [])
    if info.is_main:
        save_config(out_dir / "config.json", config)
    gw = wrap_ddp(g, info)
    dw = wrap_ddp(d, info) if d is not None else None
    if config.compile and _can_compile(info):  # torch.compile of a module is a module (OptimizedModule)
        gw = cast(nn.Module, torch.compile(gw))
        dw = cast(nn.Module, torch.compile(dw)) if dw is not None else None
    step: GANStep | RegressionStep = (
        GANStep(gw, dw, opt_g, opt_d, config.recon_weight, config.recon_loss, config.recon_samples)
        if dw is not None
        else RegressionStep(gw, opt_g)
    )
    n = len(data.x)
    gb, lb = config.batch_size, config.batch_size // info.world_size
    steps = n // gb
    if config.max_steps_per_epoch:
        steps = min(steps, config.max_steps_per_epoch)
    if steps == 0:
        raise ConfigError(f"the training split has {n} samples, fewer than one batch of {gb}")
    latent = g.latent_size
    lo, hi = info.rank * lb, (info.rank + 1) * lb
    for epoch in range(start + 1, config.epochs + 1):
        perm = torch.from_numpy(np.random.default_rng([config.seed, epoch]).permutation(n)).to(data.x.device)
        sums = torch.zeros(len(GANLosses.NAMES) if d is not None else 1, dtype=torch.float64)
        t0 = time.perf_counter()
        bar = tqdm(range(steps), desc=f"epoch {epoch}/{config.epochs}", disable=not (progress and info.is_main),
                   leave=False, dynamic_ncols=True)
        for s in bar:
            idx = perm[s * gb : (s + 1) * gb][lo:hi]  # this rank's slice of the global batch
            x, y = data.x.index_select(0, idx), data.y.index_select(0, idx)  # (b, dx), (b, dy)
            if isinstance(step, GANStep):
                z = torch.randn(gb, latent, device=x.device)[lo:hi] if latent else None  # same draws on every rank
                losses = step(x, y, z).stack()
            else:
                losses = step(x, y).reshape(1)
            sums += losses.double().cpu()
            if s % 50 == 0 and info.is_main and progress:
                bar.set_postfix({k: f"{v:.3f}" for k, v in zip(_names(d), (sums / (s + 1)).tolist(), strict=True)})
        bar.close()
        elapsed = time.perf_counter() - t0
        rng = ckpt_io.rng_state()  # the training RNG at the end of the epoch, before validation
        means = all_reduce_mean(sums / steps, info).tolist()
        record: dict[str, Any] = {"epoch": epoch, "steps": steps, "samples": steps * gb, "time_s": round(elapsed, 3),
                                  "samples_per_s": round(steps * gb / elapsed, 1)}
        record.update(dict(zip(_names(d), means, strict=True)))
        if info.is_main:
            record.update(_validate(config, g, d, data, epoch))
            history = history + [record]
            _save_epoch(config, out_dir, ds, g, d, opt_g, opt_d, epoch, history, rng)
        barrier(info)
    return history


def _save_epoch(config, out_dir, ds, g, d, opt_g, opt_d, epoch: int, history: list[dict[str, Any]], rng) -> None:
    """The epoch's checkpoint (atomic), the log, the curves and the log line (main process only)."""
    ckpt_io.save_checkpoint(
        ckpt_io.checkpoint_path(out_dir, epoch),
        config=config_to_dict(config),
        layout=ds.layout,
        norm=ds.norm,
        generator=g,
        discriminator=d,
        opt_g=opt_g,
        opt_d=opt_d,
        epoch=epoch,
        history=history,
        rng=rng,
    )
    _write_log(out_dir, history)
    if config.plot:
        plot_curves(history, out_dir / "curves.png", config.model.kind)
    record = history[-1]
    log.info("epoch %d: %s", epoch, {k: round(v, 4) for k, v in record.items() if isinstance(v, float)})


def _names(d) -> tuple[str, ...]:
    return GANLosses.NAMES if d is not None else ("loss_mse",)
