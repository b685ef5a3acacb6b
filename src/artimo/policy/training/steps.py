"""One optimisation step of each training objective: the cGAN (BCE) and the MSE regression.

Shared by the trainer and ``benchmarks/train_step.py``. The GAN step does one generator forward:
the discriminator is updated on ``[real, fake.detach()]`` in one batch (one forward, which also suits
DDP), then the generator is updated through the updated discriminator, whose parameters are frozen
for that backward pass (no wasted weight gradients, no DDP hooks firing).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from artimo.policy.training.distributed import unwrap

__all__ = ["GANLosses", "GANStep", "RegressionStep", "best_of_k", "reconstruction"]


@dataclasses.dataclass
class GANLosses:
    """Detached losses of one step.

    Generator total, its adversarial part, reconstruction, discriminator, D(real), D(fake).
    """

    loss_g: torch.Tensor
    loss_adv: torch.Tensor
    loss_rec: torch.Tensor
    loss_d: torch.Tensor
    d_real: torch.Tensor
    d_fake: torch.Tensor

    def stack(self) -> torch.Tensor:
        """The six values as one ``(6,)`` tensor (for accumulation and all-reduce)."""
        return torch.stack([self.loss_g, self.loss_adv, self.loss_rec, self.loss_d, self.d_real, self.d_fake])

    NAMES = ("loss_g", "loss_adv", "loss_rec", "loss_d", "d_real", "d_fake")


def reconstruction(kind: Literal["l1", "mse"], y_hat: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean L1 or squared error between normalized outputs."""
    return F.l1_loss(y_hat, y) if kind == "l1" else F.mse_loss(y_hat, y)


def best_of_k(kind: Literal["l1", "mse"], y_hat: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of the smallest of K samples' mean L1 or squared errors.

    Args:
        y_hat: ``(K, B, dy)`` K samples per condition; y: ``(B, dy)`` the data.
    """
    err = (y_hat - y).abs() if kind == "l1" else (y_hat - y).square()  # (K, B, dy)
    return err.mean(dim=2).min(dim=0).values.mean()


class GANStep:
    """Binary cross-entropy cGAN step (Goodfellow et al.): D then G, each with its own Adam.

    ``loss_d = BCE(D(x, y), 1) + BCE(D(x, G(x, z)), 0)``;
    ``loss_g = BCE(D(x, G(x, z)), 1) + recon_weight * rec(G(x, z), y)``.

    With ``recon_samples = K > 1`` (latent models only) the generator draws K latents per condition
    and the reconstruction term is the best of the K (the mean over the batch of the smallest
    per-sample error: the "best-of-many" / variety loss of Bhattacharyya et al. 2018 and Social GAN),
    so that it pulls one sample to the data instead of every sample to the conditional mean; the
    adversarial term is the mean over all K samples, which keeps each of them plausible. The
    discriminator sees the first sample of each condition.
    """

    def __init__(
        self,
        generator: nn.Module,
        discriminator: nn.Module,
        opt_g: torch.optim.Optimizer,
        opt_d: torch.optim.Optimizer,
        recon_weight: float = 0.0,
        recon_loss: Literal["l1", "mse"] = "l1",
        recon_samples: int = 1,
    ) -> None:
        self.g, self.d = generator, discriminator
        self.opt_g, self.opt_d = opt_g, opt_d
        self.recon_weight, self.recon_loss = recon_weight, recon_loss
        self.recon_samples = recon_samples
        self._d_params = list(unwrap(discriminator).parameters())
        self._targets: dict[int, torch.Tensor] = {}

    def _target(self, b: int, device: torch.device) -> torch.Tensor:
        if b not in self._targets:
            self._targets[b] = torch.cat([torch.ones(b, device=device), torch.zeros(b, device=device)])  # (2B,)
        return self._targets[b]

    def __call__(self, x: torch.Tensor, y: torch.Tensor, z: torch.Tensor | None) -> GANLosses:
        b, k = x.shape[0], self.recon_samples if z is not None else 1
        if z is not None and k > 1:
            zk = torch.cat([z, torch.randn(b * (k - 1), z.shape[1], device=z.device, dtype=z.dtype)])  # (K B, L)
            y_all = self.g(x.repeat(k, 1), zk)  # (K B, dy), sample i of condition j at row i B + j
        else:
            y_all = self.g(x, z)  # (B, dy)
        y_fake = y_all[:b]  # (B, dy)
        # discriminator: real and fake in one batch
        logits = self.d(torch.cat([x, x]), torch.cat([y, y_fake.detach()]))  # (2B,)
        loss_d = 2.0 * F.binary_cross_entropy_with_logits(logits, self._target(b, x.device))
        self.opt_d.zero_grad(set_to_none=True)
        loss_d.backward()
        self.opt_d.step()
        # generator: through the updated, frozen discriminator
        for p in self._d_params:
            p.requires_grad_(False)
        try:
            fake_logits = unwrap(self.d)(x.repeat(k, 1) if k > 1 else x, y_all)  # (K B,)
            loss_adv = F.binary_cross_entropy_with_logits(fake_logits, self._target(b * k, x.device)[: b * k])
            if self.recon_weight > 0:
                loss_rec = (
                    best_of_k(self.recon_loss, y_all.view(k, b, -1), y)
                    if k > 1
                    else reconstruction(self.recon_loss, y_fake, y)
                )
                loss_g = loss_adv + self.recon_weight * loss_rec
            else:
                loss_rec = loss_adv.new_zeros(())
                loss_g = loss_adv
            self.opt_g.zero_grad(set_to_none=True)
            loss_g.backward()
            self.opt_g.step()
        finally:
            for p in self._d_params:
                p.requires_grad_(True)
        with torch.no_grad():
            probs = torch.sigmoid(logits)
            return GANLosses(
                loss_g.detach(),
                loss_adv.detach(),
                loss_rec.detach(),
                loss_d.detach(),
                probs[:b].mean(),
                probs[b:].mean(),
            )


class RegressionStep:
    """MSE regression step of the deterministic baseline; returns the detached loss."""

    def __init__(self, generator: nn.Module, opt: torch.optim.Optimizer) -> None:
        self.g, self.opt = generator, opt

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        loss = F.mse_loss(self.g(x, None), y)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return loss.detach()
