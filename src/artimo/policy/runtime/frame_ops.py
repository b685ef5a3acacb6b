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
(:func:`~artimo.policy.data.root.vectors_to_root_frame`). Rows ``(v, w)`` (``w`` 1 for a position,
0 for a direction) times a :func:`homogeneous` ``(N, 4, 3)`` matrix turn and shift any number of
vectors in one batched MatMul (one small GEMM per character).
"""

from __future__ import annotations

import math

import numpy as np
import torch

__all__ = ["atan2", "const_left", "homogeneous", "lerp", "matmat", "mod1", "outer9", "sin_cos", "smoothstep", "unit",
           "yaw_matrix"]


def lerp(a: torch.Tensor, b: torch.Tensor, w: torch.Tensor | float) -> torch.Tensor:
    """``a + (b - a) w`` (broadcast)."""
    return a + (b - a) * w


def unit(v: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """``v / max(|v|, eps)`` over the last axis (``(..., 3)``)."""
    return v / torch.clamp(torch.linalg.vector_norm(v, dim=-1, keepdim=True), min=eps)  # one ReduceL2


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


def atan2(v: torch.Tensor) -> torch.Tensor:
    """``atan2(y, x)`` ``(..., 1)`` of pairs ``v (..., 2) = (y, x)`` in float64, numpy's values and signs.

    The float32 half angle ``2 atan(t)``, ``t = y / (r + x)`` for ``x >= 0`` and ``(r - x) / y`` (the
    same, without the cancellation near the negative X axis) for ``x < 0``, plus one Newton step
    ``(y cos t0 - x sin t0) / r``: the sine of the float32 angle's error (below 1e-6), so the result
    is within 1e-15 rad of numpy's (onnxruntime has no float64 Atan). 0 for ``x = y = 0``.
    """
    r = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
    y, x = v[..., 0:1], v[..., 1:2]
    t = torch.where(x >= 0, y / torch.clamp(r + x, min=1e-300), (r - x) / y)
    t0 = 2.0 * torch.atan(t.float()).to(v.dtype)
    return t0 + (y * torch.cos(t0) - x * torch.sin(t0)) / torch.clamp(r, min=1e-300)


def _f64(a) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))


_RC = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_RS = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_RY = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
_YAW = _f64(np.stack([_RS.reshape(9), _RC.reshape(9)]))  # (sin, cos) -> R flattened, less the constant
_YAW_T = _f64(np.stack([_RS.T.reshape(9), _RC.T.reshape(9)]))
_YAW0 = _f64(_RY.reshape(9))


def yaw_matrix(sc: torch.Tensor, transpose: bool = False) -> torch.Tensor:
    """``R (N, 3, 3)`` (or ``R^T``) of the yaw whose sine and cosine are ``sc (N, 1, 2)``.

    Rows ``(c, 0, s), (0, 1, 0), (-s, 0, c)``: ``v @ R`` takes row vectors into the root frame.
    A MatMul of ``(N, M, 3)`` rows by it is one small GEMM per character.
    """
    return (sc @ (_YAW_T if transpose else _YAW) + _YAW0).reshape(-1, 3, 3)


def homogeneous(rot: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """``(N, 4, 3)``: rows ``(v, w)`` times it are ``v @ rot + w shift`` (``rot (N, 3, 3)``, ``shift (N, 1, 3)``)."""
    return torch.cat([rot, shift], 1)


def _unit_rows(n: int, rows: list[int]) -> np.ndarray:
    m = np.zeros((n, len(rows)))
    m[rows, np.arange(len(rows))] = 1.0
    return m


_OUTER_A = _f64(_unit_rows(3, [i for i in range(3) for _ in range(3)]))  # (3, 9): a_i at 3 i + j
_OUTER_B = _f64(_unit_rows(3, [j for _ in range(3) for j in range(3)]))  # (3, 9): b_j at 3 i + j


def outer9(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``(..., 9)`` products ``a_i b_j`` (row-major) of ``(..., 3)`` vectors.

    Two thin GEMMs and a product of equal shapes: onnxruntime broadcasts ``(..., 3, 1) * (..., 1, 3)``
    element by element, several times slower for a crowd.
    """
    return (a @ _OUTER_A) * (b @ _OUTER_B)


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
