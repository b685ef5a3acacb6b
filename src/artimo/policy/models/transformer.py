"""The transformer generator (paper §3.3): the main contribution.

``x (B, dx)`` -> N tokens of D = 12 (:mod:`artimo.policy.models.tokens`) -> 5 blocks of single-head
dot-product self-attention with a feed-forward net, layer norm and residuals -> flatten -> 3 dense
layers of width 1024 -> ``y (B, dy)``. The paper's transformer has no latent vector (stochasticity
from dropout and the adversarial training only; ``latent_size = 0``, the default). With
``latent_size > 0`` a latent ``z (B, latent_size)`` is concatenated to the flattened tokens before the
dense layers (issue 22, item 2: a latent that matters, trained with a best-of-K reconstruction term,
see :class:`~artimo.policy.training.steps.GANStep`); its input weights start at zero when such a model
is initialised from one without a latent (:func:`~artimo.policy.models.checkpoint.widen_state`).

Where the paper is silent: blocks are pre-norm (LayerNorm before attention and before the
feed-forward net, GPT-2 style, stable without warm-up); a learned per-token embedding is added to
the tokens (``positional``) so that attention can tell which joint or block a token is; there is
no final layer norm (see :class:`TransformerTrunk`); the
feed-forward net is 12 -> 48 -> 12 with GELU; dense layers use ELU as LMP does, with dropout before
each dense layer.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import torch
import torch.nn.functional as F
from torch import nn

from artimo.errors import ConfigError
from artimo.policy.data.layout import Layout
from artimo.policy.models.generator import Generator
from artimo.policy.models.tokens import TOKEN_SIZE, Tokenizer

__all__ = ["SelfAttention", "TransformerBlock", "TransformerConfig", "TransformerGenerator", "TransformerTrunk"]


@dataclasses.dataclass
class TransformerConfig:
    """Settings of the transformer generator (paper values by default).

    Attributes:
        blocks: number of transformer blocks (paper: 5).
        ff_hidden: hidden width of each block's feed-forward net.
        positional: add a learned embedding per token position.
        width: width of the dense layers (paper: 1024).
        dense_layers: number of dense layers after flattening, the last one the output (paper: 3).
        dropout: dropout probability before each dense layer.
        attn_dropout: dropout on the attention weights and block outputs.
        latent_size: size of the latent ``z`` fed to the dense layers (0: none, the paper's model).
    """

    blocks: int = 5
    ff_hidden: int = 48
    positional: bool = True
    width: int = 1024
    dense_layers: int = 3
    dropout: float = 0.3
    attn_dropout: float = 0.0
    latent_size: int = 0

    def __post_init__(self) -> None:
        if self.latent_size < 0:
            raise ConfigError(f"TransformerConfig: latent_size >= 0 expected, got {self.latent_size}")


class SelfAttention(nn.Module):
    """Single-head scaled dot-product self-attention over tokens ``(B, N, D)``.

    Evaluation, and training without attention dropout (the default), spell out
    ``softmax(q k^T / sqrt(D)) v`` with a constant scale; training with attention dropout uses
    PyTorch's fused SDPA kernel. Both compute the same function. The explicit form exports to an ONNX
    graph of half the nodes (no Shape/Sqrt/Slice chains from the SDPA decomposition), is the faster one
    at batch 1, where every kernel launch counts (benchmarks/controller.py), and in the 2-thread
    training step, where the flash kernel on 12-wide tokens was a fifth of the time
    (docs/tuning.md#training-speed).
    """

    def __init__(self, dim: int, dropout: float) -> None:
        super().__init__()
        self.dim = dim
        self.scale = 1.0 / math.sqrt(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.dropout = dropout

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        if not self.training or self.dropout == 0.0:
            q, k, v = self.qkv(h).split(self.dim, dim=-1)  # 3 x (B, N, D)
            att = torch.softmax((q * self.scale) @ k.transpose(-2, -1), dim=-1)  # (B, N, N)
            return self.proj(att @ v)  # (B, N, D)
        # one head as (B, 1, N, D): 4-D inputs select the fused flash kernel on CPU (3-D ones fall back to math)
        q, k, v = self.qkv(h).unsqueeze(1).chunk(3, dim=-1)  # 3 x (B, 1, N, D)
        a = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout)  # (B, 1, N, D)
        return self.proj(a.squeeze(1))  # (B, N, D)


class TransformerBlock(nn.Module):
    """Pre-norm block: ``h + attn(ln(h))`` then ``h + ff(ln(h))``."""

    def __init__(self, dim: int, ff_hidden: int, dropout: float) -> None:
        super().__init__()
        self.ln1 = nn.LayerNorm(dim)
        self.attn = SelfAttention(dim, dropout)
        self.ln2 = nn.LayerNorm(dim)
        self.ff = nn.Sequential(nn.Linear(dim, ff_hidden), nn.GELU(), nn.Linear(ff_hidden, dim), nn.Dropout(dropout))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        h = h + self.attn(self.ln1(h))  # (B, N, D)
        return h + self.ff(self.ln2(h))  # (B, N, D)


class TransformerTrunk(nn.Module):
    """Tokens -> blocks -> flattened ``(B, N * D)``; shared with the hybrid.

    No final layer norm: over a token's 12 heterogeneous numbers it would erase each token's mean and
    scale (a joint's offset), which the dense layers need; the pre-norm residual stream keeps them.
    """

    def __init__(self, layout: Layout, blocks: int, ff_hidden: int, positional: bool, dropout: float) -> None:
        super().__init__()
        self.tokenizer = Tokenizer(layout)
        n, d = self.tokenizer.num_tokens, TOKEN_SIZE
        self.pos = nn.Parameter(torch.zeros(n, d)) if positional else None
        self.blocks = nn.ModuleList(TransformerBlock(d, ff_hidden, dropout) for _ in range(blocks))
        self.out_size = n * d

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.tokenizer(x)  # (B, N, D)
        if self.pos is not None:
            h = h + self.pos  # (B, N, D)
        for block in self.blocks:
            h = block(h)  # (B, N, D)
        return h.flatten(1)  # (B, N * D)


class TransformerGenerator(Generator):
    """The transformer generator; with ``config.latent_size == 0`` (the paper's) ``z`` is ignored."""

    def __init__(self, config: TransformerConfig, layout: Layout) -> None:
        super().__init__()
        self.config = config
        self.layout = layout
        self.latent_size = config.latent_size
        self.trunk = TransformerTrunk(layout, config.blocks, config.ff_hidden, config.positional, config.attn_dropout)
        width_in = self.trunk.out_size + config.latent_size
        sizes = [width_in] + [config.width] * (config.dense_layers - 1) + [layout.y.size]
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(itertools.pairwise(sizes)):
            layers += [nn.Dropout(config.dropout), nn.Linear(a, b)]
            if i < len(sizes) - 2:
                layers.append(nn.ELU())
        self.head = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        h = self.trunk(x)  # (B, N * D)
        if self.latent_size:
            h = torch.cat([h, self._latent(x, z)], dim=1)  # (B, N * D + latent)
        return self.head(h)  # (B, dy)
