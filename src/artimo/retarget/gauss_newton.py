"""A box-constrained Levenberg-Marquardt (damped Gauss-Newton) solver for small least squares.

Minimises ``|r(x)|^2`` subject to ``lower <= x <= upper`` given a function returning ``r`` and its
Jacobian ``J``. Each iteration solves ``(J^T J + lambda diag(1 + J^T J)) dx = -J^T r`` on the free
variables (those not held at a bound by a gradient pointing outward: an active set), projects
``x + dx`` onto the box, and keeps the step only if the cost fell (otherwise ``lambda`` grows tenfold).
Bounds are therefore never violated. With a warm start from the previous frame two or three
iterations reach the optimum; each costs one residual-and-Jacobian evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["GaussNewtonResult", "solve_box_least_squares"]


@dataclass(frozen=True)
class GaussNewtonResult:
    """Outcome of :func:`solve_box_least_squares`.

    Attributes:
        x: (n,) the solution, inside the bounds.
        cost: ``|r(x)|^2``.
        evaluations: residual-and-Jacobian evaluations used (the iteration count reported).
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
        max_iterations: steps tried at most (accepted or rejected).
        step_tolerance: stop when the largest accepted step component is below this.
        cost_tolerance: or when an accepted step lowers the cost by less than this fraction.
        damping: initial Levenberg-Marquardt ``lambda``.
    """
    x = np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
    r, jac = residual_jacobian(x)
    cost = float(r @ r)
    evaluations = 1
    lam = damping
    n = x.shape[0]
    eye = np.eye(n, dtype=bool)
    for _ in range(max_iterations):
        g = jac.T @ r
        h = jac.T @ jac
        held = ((x <= lower) & (g > 0.0)) | ((x >= upper) & (g < 0.0))
        h[eye] += lam * (1.0 + h[eye])
        if held.any():
            h[held, :] = 0.0
            h[:, held] = 0.0
            h[held, held] = 1.0
            g = np.where(held, 0.0, g)
        dx = -np.linalg.solve(h, g)
        x_new = np.clip(x + dx, lower, upper)
        r_new, jac_new = residual_jacobian(x_new)
        evaluations += 1
        cost_new = float(r_new @ r_new)
        if cost_new <= cost:
            step = float(np.max(np.abs(x_new - x)))
            small = cost - cost_new <= cost_tolerance * cost
            x, r, jac, cost = x_new, r_new, jac_new, cost_new
            lam = max(lam * 0.1, 1e-12)
            if step < step_tolerance or small:
                return GaussNewtonResult(x, cost, evaluations, True)
        else:
            lam = max(lam * 10.0, 1e-6)
    return GaussNewtonResult(x, cost, evaluations, False)
