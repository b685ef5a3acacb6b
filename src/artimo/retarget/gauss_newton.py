"""A box-constrained Levenberg-Marquardt (damped Gauss-Newton) solver for small least squares.

Minimises ``|r(x)|^2`` subject to ``lower <= x <= upper`` given a function returning ``r`` and its
Jacobian ``J``. Each iteration solves ``(J^T J + lambda diag(1 + J^T J)) dx = -J^T r`` on the free
variables (those not held at a bound by a gradient pointing outward: an active set), projects
``x + dx`` onto the box and backtracks along the projected path (steps 1, 0.3, 0.09...) until the cost
falls; ``lambda`` shrinks after a full step and grows after a shortened one.
Bounds are therefore never violated. With a warm start from the previous frame two or three
iterations reach the optimum; each costs one residual-and-Jacobian evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv

__all__ = ["GaussNewtonResult", "solve_box_least_squares"]


@dataclass(frozen=True)
class GaussNewtonResult:
    """Outcome of :func:`solve_box_least_squares`.

    Attributes:
        x: (n,) the solution, inside the bounds.
        cost: ``|r(x)|^2``.
        evaluations: residual-and-Jacobian evaluations used, the first included (the iteration count
            reported).
        converged: whether the step fell below the tolerance before the iteration cap.
    """

    x: np.ndarray
    cost: float
    evaluations: int
    converged: bool


def solve_box_least_squares(
    residual_jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iterations: int = 5,
    step_tolerance: float = 1e-6,
    damping: float = 1e-6,
    cost_tolerance: float = 1e-6,
) -> GaussNewtonResult:
    """Minimise ``|r(x)|^2`` on the box ``[lower, upper]`` from ``x0`` (clipped into the box first).

    Args:
        residual_jacobian: ``x (n,) -> (r (m,), J (m, n))``.
        x0: (n,) start.
        lower, upper: (n,) bounds (``-inf``/``inf`` for free variables), ``lower <= upper``.
        max_iterations: evaluations after the first one at most (trial points included).
        step_tolerance: stop when the largest accepted step component is below this.
        cost_tolerance: or when a full (not shortened) step lowers the cost by less than this fraction.
        damping: initial Levenberg-Marquardt ``lambda``.
    """
    x = np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
    r, jac = residual_jacobian(x)
    cost = float(r @ r)
    evaluations = 1
    lam = damping
    n = x.shape[0]
    eye = np.eye(n, dtype=bool)
    while evaluations <= max_iterations:
        g = jac.T @ r
        h = jac.T @ jac
        held = ((x <= lower) & (g > 0.0)) | ((x >= upper) & (g < 0.0))
        h[eye] += lam * (1.0 + h[eye])
        if held.any():
            h[held, :] = 0.0
            h[:, held] = 0.0
            h[held, held] = 1.0
            g = np.where(held, 0.0, g)
        _, sol, info = dposv(h, g)  # Cholesky: h is symmetric positive definite (damped normal equations)
        dx = -(sol if info == 0 else np.linalg.lstsq(h, g, rcond=None)[0])
        # Backtrack along the projected step until the cost falls (each trial: one evaluation).
        alpha = 1.0
        while True:
            x_new = np.clip(x + alpha * dx, lower, upper)
            r_new, jac_new = residual_jacobian(x_new)
            evaluations += 1
            cost_new = float(r_new @ r_new)
            if cost_new <= cost or evaluations > max_iterations:
                break
            alpha *= 0.3
        if cost_new > cost:
            return GaussNewtonResult(x, cost, evaluations, False)
        step = float(np.max(np.abs(x_new - x)))
        small = alpha == 1.0 and cost - cost_new <= cost_tolerance * cost  # a full step that hardly helps
        x, r, jac, cost = x_new, r_new, jac_new, cost_new
        # Levenberg-Marquardt damping: less after a full step, more after a shortened one.
        lam = max(lam * 0.1, 1e-12) if alpha == 1.0 else min(lam * 10.0 + 1e-4, 1e3)
        if step < step_tolerance or small:
            return GaussNewtonResult(x, cost, evaluations, True)
    return GaussNewtonResult(x, cost, evaluations, False)
