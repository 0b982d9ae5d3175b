"""Pure functions of the LWR expectation-improvement measurements in this folder.

Used by ``mechanism.py``, ``filtered.py``, ``simulate.py`` and ``chain_outliers.py`` and
tested by ``paper/why-lwrex/test_why_lwrex.py``. Nothing here simulates or opens a database.

Units: ``scaled`` means the LWR model's own input coordinates ξ = (x − centre) / scale
(docs/lwr.md, "Input scaling"), in which its kernel widths c_k are given.
"""

from __future__ import annotations

import math

import numpy as np

PUSH_LIMIT = 0.01  # m; a receiver moved farther than this by x2 was pushed (as why-st5)


def displacement(x2) -> float:
    """How far the receiver had moved by x2 (m), from x2's arctan terms d_rcv_x, d_rcv_y
    (the St5 read-out stores atan of the displacement per axis)."""
    x2 = np.asarray(x2, float)
    if x2.ndim != 1 or x2.size < 2:
        raise ValueError(f"displacement: x2 must be a state vector of >= 2 values, got {x2.shape}")
    return math.hypot(math.tan(x2[0]), math.tan(x2[1]))


def pushed(x2) -> bool:
    """Whether an St5 episode pushed the receiver: it had moved more than ``PUSH_LIMIT``
    by x2, before the pour (paper/why-st5's definition)."""
    return displacement(x2) > PUSH_LIMIT


def kernel_weights(query, variance, samples, width_sq) -> np.ndarray:
    """LWR's kernel weights w_k (M,) of one query, scaled to a largest of 1.

    w_k = exp(−½ Σ_d (ξ_d − ξ_kd)² / (c_k² + σ_d²)) (docs/lwr.md, "What it computes"):
    ``query`` ξ (D,) and ``samples`` ξ_k (M, D) in scaled units, ``variance`` σ² (D,) the
    query's input variances in scaled units (zeros: the expectation improvement off),
    ``width_sq`` c_k² (M,).
    """
    q = np.asarray(query, float)
    v = np.asarray(variance, float)
    x = np.asarray(samples, float)
    c2 = np.asarray(width_sq, float)
    if x.ndim != 2 or q.shape != (x.shape[1],) or v.shape != q.shape or c2.shape != (len(x),):
        raise ValueError(
            f"kernel_weights: need query (D,), variance (D,), samples (M, D), width_sq (M,); "
            f"got {q.shape}, {v.shape}, {x.shape}, {c2.shape}"
        )
    if len(x) == 0:
        raise ValueError("kernel_weights: no samples")
    if np.any(v < 0) or np.any(c2 <= 0):
        raise ValueError("kernel_weights: variances must be >= 0 and widths > 0")
    exponent = np.sum((q - x) ** 2 / (c2[:, None] + v[None, :]), axis=1)
    return np.exp(-0.5 * (exponent - exponent.min()))


def effective_samples(weights) -> float:
    """Kish's effective sample size (Σw)² / Σw² of a weighting (1 … M)."""
    w = np.asarray(weights, float)
    if w.ndim != 1 or w.size == 0 or np.any(w < 0) or not np.any(w > 0):
        raise ValueError("effective_samples: need a non-empty vector of weights >= 0, not all 0")
    return float(w.sum() ** 2 / np.sum(w**2))


def widening(variance, width_sq, weights) -> np.ndarray:
    """σ_d² / c_k² per input dimension (D,), averaged over the kernels with ``weights``:
    how much the expectation improvement widens the kernels that make the prediction
    (0: not at all; 1: each kernel's variance doubles along d)."""
    v = np.asarray(variance, float)
    c2 = np.asarray(width_sq, float)
    w = np.asarray(weights, float)
    if c2.shape != w.shape or c2.ndim != 1 or v.ndim != 1:
        raise ValueError(
            "widening: need variance (D,), width_sq and weights (M,), got "
            f"{v.shape}, {c2.shape}, {w.shape}"
        )
    if not np.any(w > 0):
        raise ValueError("widening: every weight is 0")
    return v * float(np.sum(w / c2) / np.sum(w))


def share(weights, mask) -> float:
    """The fraction of the total weight on the samples where ``mask`` is true."""
    w = np.asarray(weights, float)
    m = np.asarray(mask, bool)
    if w.shape != m.shape or w.ndim != 1:
        raise ValueError(f"share: weights and mask must be (M,) alike, got {w.shape}, {m.shape}")
    return float(w[m].sum() / w.sum())


def quartiles(values) -> dict[str, float]:
    """Median and the 25 % / 75 % quantiles of finite ``values``."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("quartiles: no finite values")
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return {"median": float(q50), "q25": float(q25), "q75": float(q75), "n": int(v.size)}


def per_trial_means(rows, key, value) -> tuple[list, np.ndarray]:
    """Group ``rows`` by ``key(row)`` and average ``value(row)`` per group: (keys in
    sorted order, means)."""
    groups: dict = {}
    for row in rows:
        groups.setdefault(key(row), []).append(value(row))
    if not groups:
        raise ValueError("per_trial_means: no rows")
    keys = sorted(groups)
    return keys, np.array([float(np.mean(groups[k])) for k in keys])


def outliers(outputs, fraction: float, factor: float, rng: np.random.Generator) -> tuple:
    """Heavy-tailed outliers in a process's training outputs: a random ``fraction`` of the
    rows (rounded; at least one when fraction > 0) is shifted by ``factor`` times the
    outputs' SD in every dimension, with a random sign per row and dimension (a dimension
    with no spread counts an SD of 1). Returns (new outputs (M, D), rows changed (M,) bool).
    """
    y = np.asarray(outputs, float)
    if y.ndim != 2 or len(y) == 0:
        raise ValueError(f"outliers: outputs must be (M, D) with M >= 1, got {y.shape}")
    if not 0 <= fraction <= 1 or factor < 0:
        raise ValueError("outliers: need 0 <= fraction <= 1 and factor >= 0")
    count = 0 if fraction == 0 else max(1, int(round(fraction * len(y))))
    rows = np.zeros(len(y), bool)
    rows[rng.choice(len(y), count, replace=False)] = True
    spread = y.std(axis=0)
    spread = np.where(spread > 0, spread, 1.0)
    signs = rng.choice([-1.0, 1.0], size=(count, y.shape[1]))
    out = y.copy()
    out[rows] = y[rows] + factor * spread * signs
    return out, rows
