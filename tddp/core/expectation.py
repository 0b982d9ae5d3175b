"""Expected reward under a Gaussian belief from a local quadratic of R (Eq. 3, 4).

With R(x̄ + δ) ≈ δᵀAδ + bᵀδ + R(x̄), where A is *half* the Hessian:

    E[R]   = R(x̄) + tr(AΣ)                 (Eq. 3)
    var[R] = 2 tr(AΣAΣ) + bᵀΣb             (Eq. 4)

Both are exact for a quadratic R under a Gaussian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Smallest numeric step, relative to 1 + |x|, for rewards without derivatives.
MIN_RELATIVE_STEP = 1e-4


@dataclass
class Expansion:
    """R(x̄) (B,), b (B, D) and H (B, D, D) at a batch of means; A = H / 2."""

    value: np.ndarray
    gradient: np.ndarray
    hessian: np.ndarray


def numeric_steps(mean: np.ndarray, cov: np.ndarray | None) -> np.ndarray:
    """Per-dimension Taylor window: the belief's standard deviation, floored.

    A window as wide as the spread makes the expansion fit R where the belief has its
    mass (the paper's Fig. 3 uses √var); the floor keeps it a derivative for sharp beliefs.
    """
    floor = MIN_RELATIVE_STEP * (1.0 + np.abs(mean))
    if cov is None:
        return floor
    spread = np.sqrt(np.clip(np.diagonal(cov, axis1=-2, axis2=-1), 0.0, None))
    return np.maximum(spread, floor)


def numeric_expansion(function, mean: np.ndarray, steps: np.ndarray) -> Expansion:
    """Central-difference value, gradient and Hessian of ``function`` ((N, D) -> (N,)).

    All 1 + 2D + 2D(D-1) points of the batch are evaluated in one call.
    """
    batch, dim = mean.shape
    eye = np.eye(dim)
    offsets = [np.zeros((batch, dim))]
    for d in range(dim):
        offsets += [steps[:, d, None] * eye[d], -steps[:, d, None] * eye[d]]
    pairs = [(d, e) for d in range(dim) for e in range(d + 1, dim)]
    for d, e in pairs:
        hd, he = steps[:, d, None] * eye[d], steps[:, e, None] * eye[e]
        offsets += [hd + he, hd - he, -hd + he, -hd - he]
    points = mean[:, None, :] + np.stack(offsets, axis=1)
    values = np.asarray(function(points.reshape(-1, dim)), dtype=float).reshape(batch, -1)
    f0 = values[:, 0]
    plus, minus = values[:, 1 : 1 + 2 * dim : 2], values[:, 2 : 2 + 2 * dim : 2]
    gradient = (plus - minus) / (2.0 * steps)
    hessian = np.zeros((batch, dim, dim))
    index = np.arange(dim)
    hessian[:, index, index] = (plus - 2.0 * f0[:, None] + minus) / steps**2
    base = 1 + 2 * dim
    for k, (d, e) in enumerate(pairs):
        pp, pm, mp, mm = (values[:, base + 4 * k + j] for j in range(4))
        hde = (pp - pm - mp + mm) / (4.0 * steps[:, d] * steps[:, e])
        hessian[:, d, e] = hessian[:, e, d] = hde
    return Expansion(f0, gradient, hessian)


def expand(reward, mean: np.ndarray, cov: np.ndarray | None = None) -> Expansion:
    """Quadratic expansion of a reward plugin at ``mean`` (B, D).

    Uses the plugin's ``expansion``/``gradient``/``hessian`` where it has them, else
    `numeric_expansion` with `numeric_steps`.
    """
    if hasattr(reward, "expansion"):
        value, gradient, hessian = reward.expansion(mean)
        out = Expansion(
            np.asarray(value, float), np.asarray(gradient, float), np.asarray(hessian, float)
        )
    elif hasattr(reward, "gradient") and hasattr(reward, "hessian"):
        out = Expansion(
            np.asarray(reward.value(mean), float),
            np.asarray(reward.gradient(mean), float),
            np.asarray(reward.hessian(mean), float),
        )
    else:
        out = numeric_expansion(reward.value, mean, numeric_steps(mean, cov))
    return _checked(out, mean.shape)


def _checked(expansion: Expansion, shape: tuple[int, int]) -> Expansion:
    # A reward returning the wrong shape would otherwise broadcast into a wrong E[R].
    batch, dim = shape
    for name, got, want in (
        ("value", expansion.value, (batch,)),
        ("gradient", expansion.gradient, (batch, dim)),
        ("hessian", expansion.hessian, (batch, dim, dim)),
    ):
        if got.shape != want:
            raise ValueError(
                f"its {name} has shape {got.shape} for a batch of {batch}; expected {want}"
            )
    return expansion


def moments(expansion: Expansion, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """E[R] and var[R] (each (B,)) of Eq. 3 and 4, with A = H / 2."""
    a = 0.5 * expansion.hessian
    a_sigma = a @ cov
    mean = expansion.value + np.trace(a_sigma, axis1=-2, axis2=-1)
    b = expansion.gradient
    variance = 2.0 * np.einsum("bij,bji->b", a_sigma, a_sigma) + np.einsum(
        "bi,bij,bj->b", b, cov, b
    )
    return mean, np.maximum(variance, 0.0)
