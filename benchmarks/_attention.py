"""Attention forwards patched in by benchmarks/train_step.py to time one against the other."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def manual_attention(self, h: torch.Tensor) -> torch.Tensor:
    """The naive loop's attention: ``softmax(Q K^T / sqrt d) V`` from ``chunk``, scaled after the matmul."""
    q, k, v = self.qkv(h).chunk(3, dim=-1)
    att = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(q.shape[-1]), dim=-1)
    return self.proj(att @ v)


def sdpa_attention(self, h: torch.Tensor) -> torch.Tensor:
    """The training path before the explicit formula: the fused SDPA kernel on 4-D single-head inputs."""
    if not self.training:
        return type(self).forward(self, h)
    q, k, v = self.qkv(h).unsqueeze(1).chunk(3, dim=-1)  # 3 x (B, 1, N, D)
    a = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout)  # (B, 1, N, D)
    return self.proj(a.squeeze(1))  # (B, N, D)
