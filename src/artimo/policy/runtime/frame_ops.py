"""Torch versions of the controller's array maths, batched over characters, for :mod:`frame_graph`.

Every function takes tensors with a leading batch axis ``N`` (characters) and mirrors a numpy
function used by :class:`~artimo.policy.runtime.controller.Controller`, in float64 and with
operators onnxruntime's CPU provider runs in float64. The one exception is ``atan``, which
onnxruntime implements in float32 only: :func:`atan2` takes the float32 angle and refines it with
one Newton step in float64 (error below 1e-15 rad).

The functions are written for a small ONNX graph: onnxruntime's cost per node (about a
microsecond on one thread) is that of a small kernel, so the node count sets the time of the
non-network part of a frame. Picking, summing and scattering components are products with
constant 0/1 matrices whose right operand is 2-D (one GEMM however many batch axes lead), not
chains of Gather, Unsqueeze and Concat; cosines are sines of the angle plus ``pi / 2``.

Root frames: yaw ``theta`` about +Y; ``R(theta)`` has rows ``(c, 0, s), (0, 1, 0), (-s, 0, c)``,
so row vectors go into the root frame as ``v @ R`` and back as ``v @ R^T``
(:func:`~artimo.policy.data.root.vectors_to_root_frame`). :func:`rotate_rows` does either for
any number of vectors in three nodes, from the ``(N, 1, 9)`` coefficients of :func:`yaw_coef`.
"""

from __future__ import annotations

import math

import numpy as np
import torch

__all__ = ["INTO_ROOT", "OUT_OF_ROOT", "atan2", "const_left", "lerp", "matmat", "mod1", "outer9", "rotate_rows",
           "sin_cos", "smoothstep", "unit", "yaw_coef"]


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


_QUARTER = torch.tensor([0.0, math.pi / 2], dtype=torch.float64)


def sin_cos(angle: torch.Tensor) -> torch.Tensor:
    """``(..., 2)`` sine and cosine of angles ``(..., 1)`` rad, in one Sin node."""
    return torch.sin(angle + _QUARTER)


def atan2(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``atan2(y, x)`` in float64: the float32 angle plus one Newton step (0 where ``x = y = 0``)."""
    t0 = torch.atan2(y.float(), x.float()).to(y.dtype)
    c, s = torch.cos(t0), torch.sin(t0)
    num = y * c - x * s  # r sin(t - t0)
    den = x * c + y * s  # r cos(t - t0), > 0 unless r = 0
    return t0 + num / torch.where(den > 0, den, torch.ones_like(den))


def _f64(a) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


_RC = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_RS = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_RY = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
#: ``v @ INTO_ROOT`` ``(..., 9)``: ``v @ RC, v @ RS, v @ RY`` side by side (``R = c RC + s RS + RY``).
INTO_ROOT = _f64(np.concatenate([_RC, _RS, _RY], 1))
#: The same for ``v @ R^T`` (out of the root frame).
OUT_OF_ROOT = _f64(np.concatenate([_RC.T, _RS.T, _RY.T], 1))
_SUM3 = _f64(np.tile(np.eye(3), (3, 1)))  # (9, 3): the three products summed
_COEF = _f64(np.kron([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], np.ones((1, 3))))  # (sin, cos) -> (c, c, c, s, s, s, 0, 0, 0)
_COEF0 = _f64([0.0] * 6 + [1.0] * 3)


def yaw_coef(sc: torch.Tensor) -> torch.Tensor:
    """Coefficients ``(N, 1, 9)`` ``(c, c, c, s, s, s, 1, 1, 1)`` of :func:`rotate_rows` from sin, cos ``(N, 1, 2)``."""
    return sc @ _COEF + _COEF0


def rotate_rows(v: torch.Tensor, coef: torch.Tensor, basis: torch.Tensor) -> torch.Tensor:
    """Row vectors ``v (N, M, 3)`` times the yaw rotation of ``coef (N, 1, 9)``: ``basis`` INTO_ROOT or OUT_OF_ROOT."""
    return ((v @ basis) * coef) @ _SUM3


def outer9(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``(..., 9)`` products ``a_i b_j`` (row-major) of ``(..., 3)`` vectors."""
    return (a[..., :, None] * b[..., None, :]).flatten(-2)


def _expansion(index: list[int]) -> torch.Tensor:
    e = torch.zeros(9, len(index), dtype=torch.float64)
    e[index, torch.arange(len(index))] = 1.0
    return e


#: For (N, J, 3, 3) products: a's entry (i, j) and b's entry (j, k) (or (k, j): b transposed) of
#: each term, ordered (i, k, j), as 0/1 matrices (one GEMM each).
_A_EXP = _expansion([3 * i + j for i in range(3) for k in range(3) for j in range(3)])
_B_EXP = _expansion([3 * j + k for i in range(3) for k in range(3) for j in range(3)])
_BT_EXP = _expansion([3 * k + j for i in range(3) for k in range(3) for j in range(3)])
_SUM_J = _f64(np.kron(np.eye(9), np.ones((3, 1))))  # (27, 9): the three terms of each entry summed


def matmat(a: torch.Tensor, b: torch.Tensor, transpose_b: bool = False) -> torch.Tensor:
    """Per-joint products ``a @ b`` (or ``a @ b^T``) of flattened 3x3 matrices ``(N, J, 9)`` -> ``(N, J, 9)``.

    Two expansions, one product and one summing GEMM: a batched MatMul would be one tiny GEMM per
    character and joint in onnxruntime.
    """
    return ((a @ _A_EXP) * (b @ (_BT_EXP if transpose_b else _B_EXP))) @ _SUM_J


def const_left(w: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``w (a, b) @ x (N, b, c)`` for a constant ``w``, as one GEMM (``(x^T w^T)^T``) instead of N."""
    return (x.transpose(1, 2) @ w.T).transpose(1, 2)
