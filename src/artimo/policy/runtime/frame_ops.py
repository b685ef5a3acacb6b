"""Torch versions of the controller's array maths, batched over characters, for :mod:`frame_graph`.

Every function takes tensors with a leading batch axis ``N`` (characters) and mirrors a numpy
function used by :class:`~artimo.policy.runtime.controller.Controller` (named in its docstring),
in float64 and with operators onnxruntime's CPU provider runs in float64. The one exception is
``atan``, which onnxruntime implements in float32 only: :func:`atan2` takes the float32 angle and
refines it with one Newton step in float64 (error below 1e-15 rad).

Root frames: yaw ``theta`` about +Y; ``R(theta)`` has columns ``(c, 0, -s), (0, 1, 0), (s, 0, c)``,
so row vectors go into the root frame as ``v @ R`` and back as ``v @ R^T``
(:func:`~artimo.policy.data.root.vectors_to_root_frame`).
"""

from __future__ import annotations

import math

import torch

__all__ = ["atan2", "cross", "horizontal_unit", "lerp", "mod1", "smoothstep", "unit", "wrap_angle", "yaw_matrix"]


def lerp(a: torch.Tensor, b: torch.Tensor, w: torch.Tensor | float) -> torch.Tensor:
    """``a + (b - a) w`` (broadcast)."""
    return a + (b - a) * w


def unit(v: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """``v / max(|v|, eps)`` over the last axis (``(..., 3)``)."""
    return v / torch.clamp(torch.sqrt((v * v).sum(-1, keepdim=True)), min=eps)


def smoothstep(x: torch.Tensor) -> torch.Tensor:
    """``x^2 (3 - 2 x)`` of ``x`` clipped to [0, 1]."""
    x = torch.clamp(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def mod1(x: torch.Tensor) -> torch.Tensor:
    """``x mod 1`` in [0, 1) (numpy's sign convention)."""
    return x - torch.floor(x)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to ``[-pi, pi)`` (:func:`~artimo.policy.data.root.wrap_angle`)."""
    b = a + math.pi
    return b - torch.floor(b / (2 * math.pi)) * (2 * math.pi) - math.pi


def atan2(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``atan2(y, x)`` in float64: the float32 angle plus one Newton step (0 where ``x = y = 0``)."""
    t0 = torch.atan2(y.float(), x.float()).to(y.dtype)
    c, s = torch.cos(t0), torch.sin(t0)
    num = y * c - x * s  # r sin(t - t0)
    den = x * c + y * s  # r cos(t - t0), > 0 unless r = 0
    return t0 + num / torch.where(den > 0, den, torch.ones_like(den))


def cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Cross product over the last axis of ``(..., 3)`` tensors."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return torch.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], -1)


def horizontal_unit(v: torch.Tensor) -> torch.Tensor:
    """``v`` with Y = 0, normalized (the data refuses a zero horizontal extent; here it stays 0)."""
    h = v * torch.tensor([1.0, 0.0, 1.0], dtype=v.dtype)
    return h / torch.clamp(torch.sqrt((h * h).sum(-1, keepdim=True)), min=1e-300)


def yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """``R(yaw)`` ``(..., 3, 3)`` of yaw angles ``(...)`` rad: ``v @ R`` takes row vectors into the root frame."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack([torch.stack([c, z, s], -1), torch.stack([z, o, z], -1), torch.stack([-s, z, c], -1)], -2)
