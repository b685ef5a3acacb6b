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

__all__ = ["atan2", "const_left", "cross", "direction", "horizontal_unit", "lerp", "matmat", "mod1",
           "rotation_from_cos_sin", "smoothstep", "turn_all", "unit", "vecmat", "wrap_angle", "yaw_matrix"]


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
    """Cross product over the last axis of ``(..., 3)`` tensors (as four gathers: fewer graph nodes)."""
    i, j = [1, 2, 0], [2, 0, 1]
    return a[..., i] * b[..., j] - a[..., j] * b[..., i]


def horizontal_unit(v: torch.Tensor) -> torch.Tensor:
    """``v`` with Y = 0, normalized (the data refuses a zero horizontal extent; here it stays 0)."""
    h = v * torch.tensor([1.0, 0.0, 1.0], dtype=v.dtype)
    return h / torch.clamp(torch.sqrt((h * h).sum(-1, keepdim=True)), min=1e-300)


_RC = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
_RS = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], dtype=torch.float64)
_RY = torch.tensor([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
_EX = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
_EZ = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)


def rotation_from_cos_sin(c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """``R (..., 3, 3)`` of the yaw of cosine and sine ``c, s (...)``: rows ``(c, 0, s), (0, 1, 0), (-s, 0, c)``."""
    return c[..., None, None] * _RC + s[..., None, None] * _RS + _RY


def yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """``R(yaw)`` ``(..., 3, 3)`` of yaw angles ``(...)`` rad: ``v @ R`` takes row vectors into the root frame."""
    return rotation_from_cos_sin(torch.cos(yaw), torch.sin(yaw))


def direction(yaw: torch.Tensor) -> torch.Tensor:
    """Unit forward directions ``(..., 3)`` ``(sin, 0, cos)`` of yaw angles ``(...)`` rad."""
    return torch.sin(yaw)[..., None] * _EX + torch.cos(yaw)[..., None] * _EZ


def vecmat(v: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Row vectors times one matrix per character: ``v (N, ..., a) @ m (N, a, b)`` -> ``(N, ..., b)``.

    As one GEMM per character (``(N, rows, a) @ (N, a, b)``): onnxruntime runs a MatMul whose
    batch axes broadcast as one tiny GEMM per batch element, which is a hundred times slower.
    """
    lead = [int(d) for d in v.shape[1:-1]]
    rows = int(math.prod(lead))
    return (v.reshape(-1, rows, int(v.shape[-1])) @ m).reshape(-1, *lead, int(m.shape[-1]))


def _expansion(index: list[int]) -> torch.Tensor:
    e = torch.zeros(9, len(index), dtype=torch.float64)
    e[index, torch.arange(len(index))] = 1.0
    return e


#: For (N, J, 3, 3) products: a's entry (i, j) and b's entry (j, k) of each term, ordered (i, k, j),
#: as 0/1 matrices (one GEMM each: onnxruntime gathers along a last axis element by element).
_A_EXP = _expansion([3 * i + j for i in range(3) for k in range(3) for j in range(3)])
_B_EXP = _expansion([3 * j + k for i in range(3) for k in range(3) for j in range(3)])


def matmat(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-joint matrix products ``a (N, J, 3, 3) @ b (N, J, 3, 3)``: two expansions, one product, one sum.

    A batched MatMul would be one tiny GEMM per character and joint in onnxruntime.
    """
    j = int(a.shape[1])
    prod = (a.reshape(-1, 9) @ _A_EXP) * (b.reshape(-1, 9) @ _B_EXP)  # (N J, 27)
    return prod.reshape(-1, 9, 3).sum(-1).reshape(-1, j, 3, 3)


def turn_all(t: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
    """``t (N, 3, 3) @ rot (N, J, 3, 3)`` for every joint, as one GEMM per character (``(R^T T^T)^T``)."""
    j = int(rot.shape[1])
    rt = rot.transpose(-1, -2).reshape(-1, 3 * j, 3) @ t.transpose(-1, -2)
    return rt.reshape(-1, j, 3, 3).transpose(-1, -2)


def const_left(w: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``w (a, b) @ x (N, b, c)`` for a constant ``w``, as one GEMM (``(x^T w^T)^T``) instead of N."""
    return (x.transpose(1, 2) @ w.T).transpose(1, 2)
