"""A box-constrained quadratic program by projected Newton (Bertsekas 1982).

The method crocoddyl's BoxDDP solves its per-stage QPs with: minimise
q(x) = ½ xᵀMx + cᵀx subject to lo ≤ x ≤ hi, with M symmetric positive definite on the
free coordinates. Each iteration fixes the coordinates that sit on a bound with the
gradient pushing outwards, takes the Newton step on the others and backtracks along the
projected path until q decreases (Armijo).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A coordinate within this distance of a bound counts as on it.
BOUND_TOLERANCE = 1e-12
ARMIJO = 1e-4


@dataclass
class BoxQPResult:
    """The minimiser x (K,), which coordinates are free (K,) and whether M was PD there."""

    x: np.ndarray
    free: np.ndarray
    positive_definite: bool
    iterations: int


def box_qp(
    matrix: np.ndarray,
    linear: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    start: np.ndarray | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-10,
) -> BoxQPResult:
    """argmin ½xᵀ·matrix·x + linearᵀx over lower ≤ x ≤ upper (all (K,), matrix (K, K)).

    Returns ``positive_definite=False`` (and the last iterate) when the matrix is not
    positive definite on the free coordinates, so that the caller can regularise it.
    """
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    if np.any(lower > upper):
        raise ValueError("box_qp: a lower bound is above its upper bound")
    x = np.clip(np.zeros_like(lower) if start is None else np.asarray(start, float), lower, upper)

    def value(point):
        return 0.5 * point @ matrix @ point + linear @ point

    free = np.ones(len(x), dtype=bool)
    for iteration in range(max_iterations):
        grad = matrix @ x + linear
        on_lower = (x <= lower + BOUND_TOLERANCE) & (grad > 0)
        on_upper = (x >= upper - BOUND_TOLERANCE) & (grad < 0)
        free = ~(on_lower | on_upper)
        if not free.any() or np.linalg.norm(grad[free]) <= tolerance:
            return BoxQPResult(x, free, True, iteration)
        try:
            factor = np.linalg.cholesky(matrix[np.ix_(free, free)])
        except np.linalg.LinAlgError:
            return BoxQPResult(x, free, False, iteration)
        step = np.zeros_like(x)
        step[free] = -np.linalg.solve(factor.T, np.linalg.solve(factor, grad[free]))
        current, alpha = value(x), 1.0
        while True:
            trial = np.clip(x + alpha * step, lower, upper)
            if value(trial) <= current + ARMIJO * grad @ (trial - x) or alpha < 1e-12:
                break
            alpha *= 0.5
        if np.max(np.abs(trial - x)) <= tolerance:
            return BoxQPResult(trial, free, True, iteration + 1)
        x = trial
    return BoxQPResult(x, free, True, max_iterations)
