"""The transformer with a latent (issue 22, item 2): widening a saved model, the best-of-K term, fine-tuning."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from artimo.errors import CheckpointError, ConfigError
from artimo.policy.models import checkpoint as ckpt_io
from artimo.policy.models.discriminator import Discriminator
from artimo.policy.models.registry import ModelConfig, build_generator
from artimo.policy.models.synthetic import (
    synthetic_dataset,
    synthetic_layout,
    tiny_discriminator_config,
    tiny_model_config,
)
from artimo.policy.models.transformer import TransformerConfig
from artimo.policy.training.steps import GANStep, best_of_k, reconstruction
from artimo.policy.training.train import TrainConfig, TrainData, train

LAYOUT = synthetic_layout(joints=5, sensors=2, styles=3)
DS = synthetic_dataset(320, LAYOUT, seed=3, validation=0.2)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _latent_config(latent: int = 6, dropout: float = 0.0) -> ModelConfig:
    cfg = tiny_model_config("transformer", dropout)
    return dataclasses.replace(cfg, transformer=dataclasses.replace(cfg.transformer, latent_size=latent))


def test_a_latent_changes_the_output_and_eval_without_z_uses_zero():
    torch.manual_seed(0)
    g = build_generator(_latent_config(), LAYOUT).eval()
    x = torch.randn(4, LAYOUT.x.size)
    z = g.sample_latent(4)
    assert z is not None and z.shape == (4, 6) and g.latent_size == 6
    assert not torch.allclose(g(x, z), g(x, torch.zeros_like(z)))
    torch.testing.assert_close(g(x), g(x, torch.zeros_like(z)))
    with pytest.raises(ConfigError, match="latent_size >= 0"):
        TransformerConfig(latent_size=-1)


def test_widened_model_computes_the_saved_function_for_any_latent(tmp_path: Path):
    torch.manual_seed(0)
    base = build_generator(tiny_model_config("transformer", 0.0), LAYOUT).eval()
    path = ckpt_io.save_checkpoint(tmp_path / "base.safetensors", config={}, layout=LAYOUT, norm=DS.norm,
                                   generator=base, epoch=3, history=[])
    wide = build_generator(_latent_config(), LAYOUT).eval()
    widened = ckpt_io.widen_state(wide, ckpt_io.read_checkpoint(path).group("generator"), "generator", path)
    assert widened == ["head.1.weight"]
    x = torch.randn(7, LAYOUT.x.size)
    for z in (torch.zeros(7, 6), 3.0 * torch.randn(7, 6)):
        torch.testing.assert_close(wide(x, z), base(x), rtol=0, atol=1e-6)
    # a tensor that differs in any other way is refused, naming it
    other = build_generator(dataclasses.replace(tiny_model_config("transformer"), transformer=TransformerConfig(
        blocks=2, ff_hidden=16, width=32)), LAYOUT)
    with pytest.raises(CheckpointError, match="shape mismatches"):
        ckpt_io.widen_state(other, ckpt_io.read_checkpoint(path).group("generator"), "generator", path)


def test_best_of_k_against_a_by_hand_minimum():
    y = torch.tensor([[0.0, 0.0], [1.0, 1.0]])  # (B=2, dy=2)
    y_hat = torch.tensor([[[1.0, 1.0], [1.0, 3.0]],  # sample 0
                          [[0.5, 0.0], [0.0, 0.0]]])  # sample 1   (K=2, B, dy)
    # condition 0: L1 means 1.0 and 0.25 -> 0.25; condition 1: 1.0 and 1.0 -> 1.0
    assert best_of_k("l1", y_hat, y).item() == pytest.approx((0.25 + 1.0) / 2)
    # squared: condition 0: 1.0, 0.125; condition 1: 2.0, 1.0
    assert best_of_k("mse", y_hat, y).item() == pytest.approx((0.125 + 1.0) / 2)
    # K = 1 is the plain term
    assert best_of_k("l1", y_hat[:1], y).item() == pytest.approx(reconstruction("l1", y_hat[0], y).item())


def test_gan_step_with_k_samples_reports_the_best_of_k_term():
    torch.manual_seed(0)
    data = TrainData.from_dataset(DS)
    x, y = data.x[:16], data.y[:16]
    g = build_generator(_latent_config(dropout=0.0), LAYOUT)
    d = Discriminator(tiny_discriminator_config(), LAYOUT)
    step = GANStep(g, d, torch.optim.Adam(g.parameters(), 1e-3), torch.optim.Adam(d.parameters(), 1e-4),
                   recon_weight=10.0, recon_samples=4)
    z = torch.randn(16, 6)
    with torch.no_grad():  # the term the step should report, from the same draws (before its update)
        torch.manual_seed(5)
        zk = torch.cat([z, torch.randn(48, 6)])  # (K B, latent): the step's first use of the RNG
        expected = best_of_k("l1", g(x.repeat(4, 1), zk).view(4, 16, -1), y).item()
        first_only = reconstruction("l1", g(x, z), y).item()
    torch.manual_seed(5)
    losses = step(x, y, z)
    assert losses.loss_rec.item() == pytest.approx(expected, rel=1e-5)
    assert losses.loss_rec.item() < first_only  # the best of 4 beats the first sample alone
    assert losses.loss_g.item() == pytest.approx(losses.loss_adv.item() + 10.0 * losses.loss_rec.item(), rel=1e-5)
    assert torch.isfinite(losses.loss_d) and 0 <= losses.d_fake <= 1


def test_best_of_k_fine_tuning_from_a_model_without_latent(tmp_path: Path):
    base_dir = tmp_path / "base"
    base_cfg = TrainConfig(model=tiny_model_config("transformer"), discriminator=tiny_discriminator_config(),
                           epochs=1, batch_size=32, plot=False, compile=False, recon_weight=10.0)
    train(base_cfg, base_dir, dataset=DS, progress=False)
    src = ckpt_io.latest_checkpoint(base_dir)
    assert src is not None
    cfg = dataclasses.replace(base_cfg, model=_latent_config(dropout=0.1), recon_samples=3, init_from=str(src),
                              epochs=2)
    history = train(cfg, tmp_path / "tuned", dataset=DS, progress=False)
    assert [r["epoch"] for r in history] == [1, 2] and all(r["loss_rec"] > 0 for r in history)
    g, _, _ = ckpt_io.load_generator(tmp_path / "tuned")
    assert g.latent_size == 6
    w = g.state_dict()["head.1.weight"]
    assert w[:, -6:].abs().sum() > 0  # the latent's weights learned from their zero start
    with pytest.raises(ConfigError, match="needs a model with a latent"):
        train(dataclasses.replace(base_cfg, recon_samples=2), tmp_path / "bad", dataset=DS, progress=False)
    with pytest.raises(ConfigError, match="recon_samples must be >= 1"):
        dataclasses.replace(base_cfg, recon_samples=0)


@pytest.mark.slow
def test_cli_fine_tunes_with_a_latent_and_refuses_it_for_other_models(tmp_path: Path):
    from artimo.cli import main
    from artimo.config import load_config
    from artimo.policy.data.dataset import save_dataset

    data = tmp_path / "data.npz"
    save_dataset(data, DS)
    base = ["train", "--data", str(data), "--no-progress", "--max-steps", "2", "--threads", "1", "--no-compile",
            "--epochs", "1", "--recon-weight", "10"]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    src = ckpt_io.latest_checkpoint(tmp_path / "a")
    assert main(base + ["--out", str(tmp_path / "b"), "--latent-size", "4", "--recon-samples", "2",
                        "--init-from", str(src)]) == 0
    cfg = load_config(TrainConfig, tmp_path / "b" / "config.json")
    assert (cfg.model.transformer.latent_size, cfg.recon_samples, cfg.init_from) == (4, 2, str(src))
    assert main(base + ["--out", str(tmp_path / "c"), "--model", "regression", "--latent-size", "4"]) == 1
