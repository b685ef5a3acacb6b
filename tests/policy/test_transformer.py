"""Transformer generator: shapes, finiteness, gradients, attention maths, batch independence, eval path."""

from __future__ import annotations

import math

import pytest
import torch

from artimo.policy.models.registry import build_generator
from artimo.policy.models.synthetic import synthetic_layout, tiny_model_config
from artimo.policy.models.transformer import SelfAttention, TransformerConfig, TransformerGenerator

LAYOUT = synthetic_layout(joints=6, sensors=2, styles=3)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _model(dropout=0.1):
    torch.manual_seed(0)
    return build_generator(tiny_model_config("transformer", dropout), LAYOUT)


def test_output_shape_finite_and_no_latent():
    g = _model()
    y = g(torch.randn(5, LAYOUT.x.size))
    assert isinstance(g, TransformerGenerator)
    assert y.shape == (5, LAYOUT.y.size) and torch.isfinite(y).all()
    assert g.latent_size == 0 and g.sample_latent(3) is None


def test_paper_defaults():
    cfg = TransformerConfig()
    assert (cfg.blocks, cfg.width, cfg.dense_layers) == (5, 1024, 3)
    g = TransformerGenerator(cfg, LAYOUT)
    assert len(g.trunk.blocks) == 5
    linears = [m for m in g.head if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in linears] == [1024, 1024, LAYOUT.y.size]
    assert linears[0].in_features == g.trunk.tokenizer.num_tokens * 12


def test_gradients_reach_every_parameter():
    g = _model()
    g(torch.randn(4, LAYOUT.x.size)).square().mean().backward()
    for name, p in g.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_attention_equals_the_textbook_formula():
    torch.manual_seed(1)
    att = SelfAttention(12, 0.0).eval()
    h = torch.randn(3, 9, 12)
    q, k, v = att.qkv(h).chunk(3, dim=-1)
    want = att.proj(torch.softmax(q @ k.transpose(1, 2) / math.sqrt(12), dim=-1) @ v)
    torch.testing.assert_close(att(h), want, rtol=1e-5, atol=1e-6)


def test_training_formula_equals_the_fused_kernel_with_gradients():
    """Training without attention dropout spells the formula out; it equals PyTorch's SDPA kernel."""
    torch.manual_seed(2)
    att = SelfAttention(12, 0.0).train()
    h = torch.randn(5, 52, 12, requires_grad=True)
    out = att(h)
    q, k, v = att.qkv(h).unsqueeze(1).chunk(3, dim=-1)  # 4-D: the CPU flash kernel
    fused = att.proj(torch.nn.functional.scaled_dot_product_attention(q, k, v).squeeze(1))
    torch.testing.assert_close(out, fused, rtol=1e-5, atol=1e-6)
    w = torch.randn_like(out)
    g_out = torch.autograd.grad((out * w).sum(), [h, att.qkv.weight])
    g_fused = torch.autograd.grad((fused * w).sum(), [h, att.qkv.weight])
    for a, b in zip(g_out, g_fused, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_samples_do_not_interact_and_eval_is_deterministic():
    g = _model().eval()
    x = torch.randn(6, LAYOUT.x.size)
    full = g(x)
    torch.testing.assert_close(g(x[2:3]), full[2:3], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(g(x), full, rtol=0, atol=0)


def test_dropout_makes_training_outputs_vary():
    g = _model(dropout=0.3).train()
    x = torch.randn(4, LAYOUT.x.size)
    assert not torch.allclose(g(x), g(x))


@pytest.mark.parametrize("block", ["state", "phases", "trajectory"])
def test_every_input_block_influences_the_output(block):
    g = _model().eval()
    x = torch.randn(2, LAYOUT.x.size)
    x2 = x.clone()
    x2[:, LAYOUT.x[block].slice] += 1.0
    assert (g(x) - g(x2)).abs().max() > 1e-4
