"""Compiled kernels of the ``lwr`` model: the Gaussian kernels' exponents.

e_qk = Σ_d (ξ_qd − ξ_kd)² / (c_k² + σ_qd²) is needed for every query q and sample k. With
the expectation improvement every query has its own variances, so nothing can be shared
between queries: the work is one division per query, sample and dimension. numpy spends
five passes over memory per dimension on it (subtract, square, add, divide, accumulate),
and a single query pays for a dozen calls; one compiled loop does it in one pass and takes
two dimensions per division, a/x + b/y = (a·y + b·x) / (x·y), which is as accurate (all
terms are positive, so nothing cancels) and halves the divider's work.

The kernels are compiled by numba on first use and cached beside this file (or in the
user's cache directory where that is not writable).
"""

from __future__ import annotations

import numpy as np

from tddp.plugins.models.compiled import compiled
from tddp.plugins.models.lwr_numerics import feature_sizes

#: Above this c² + σ², (c² + σ²)² could overflow: dimensions are then divided one by one.
PAIRING_LIMIT = 1e150


def kernel_exponents(
    queries: np.ndarray,
    query_var: np.ndarray,
    points_t: np.ndarray,
    width_sq: np.ndarray,
    inverse_width_sq: np.ndarray,
    largest_width_sq: float | None = None,
) -> np.ndarray:
    """e (B, M) for queries ξ_q (B, D) with variances σ² (B, D) and samples ξ_k.

    ``points_t`` is ξ_k transposed (D, M); ``width_sq`` c_k² (M,), ``inverse_width_sq``
    1 / c_k² (M,) and ``largest_width_sq`` max c_k² (computed when not given). A query
    whose variances are all zero costs no division at all.
    """
    out = np.empty((len(queries), points_t.shape[1]))
    _exponents(
        np.ascontiguousarray(queries, dtype=np.float64),
        np.ascontiguousarray(query_var, dtype=np.float64),
        points_t,
        width_sq,
        inverse_width_sq,
        _can_pair(width_sq, largest_width_sq, query_var),
        out,
    )
    return out


def _can_pair(width_sq, largest_width_sq, query_var) -> bool:
    """Whether (c_k² + σ_qd²)² stays finite for every sample and query."""
    if largest_width_sq is None:
        largest_width_sq = float(width_sq.max())
    return largest_width_sq + float(query_var.max(initial=0.0)) < PAIRING_LIMIT


@compiled
def _exponents(queries, query_var, points_t, width_sq, inverse_width_sq, paired, out):
    for b in range(len(queries)):
        _exponent_row(queries[b], query_var[b], points_t, width_sq, inverse_width_sq, paired,
                      out[b])  # fmt: skip


@compiled
def _exponent_row(query, query_var, points_t, width_sq, inverse_width_sq, paired, row):
    """row ← e_k (M,) of one query against every sample."""
    dim = len(query)
    count = points_t.shape[1]
    for k in range(count):
        row[k] = 0.0
    widened = False
    for d in range(dim):
        if query_var[d] != 0.0:
            widened = True
    if not widened:  # |ξ_q − ξ_k|² / c_k²
        for d in range(dim):
            qd = query[d]
            pd = points_t[d]
            for k in range(count):
                diff = qd - pd[k]
                row[k] += diff * diff
        for k in range(count):
            row[k] *= inverse_width_sq[k]
        return
    d = 0
    if paired:
        while d + 1 < dim:
            qa, va, pa = query[d], query_var[d], points_t[d]
            qb, vb, pb = query[d + 1], query_var[d + 1], points_t[d + 1]
            for k in range(count):
                da = qa - pa[k]
                db = qb - pb[k]
                xa = width_sq[k] + va
                xb = width_sq[k] + vb
                row[k] += (da * da * xb + db * db * xa) / (xa * xb)
            d += 2
    while d < dim:
        qd, vd, pd = query[d], query_var[d], points_t[d]
        for k in range(count):
            diff = qd - pd[k]
            row[k] += diff * diff / (width_sq[k] + vd)
        d += 1


def pruned_sums(
    queries: np.ndarray,
    query_var: np.ndarray,
    points: np.ndarray,
    points_t: np.ndarray,
    width_sq: np.ndarray,
    inverse_width_sq: np.ndarray,
    outputs: np.ndarray,
    cut: float,
    candidates: tuple[np.ndarray, np.ndarray] | None = None,
    largest_width_sq: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted feature sums W Φ (B, F) and W² Φ' (B, F') over the significant samples.

    A sample's weight is exp(−(e_k − min e) / 2); weights with e_k − min e > ``cut`` are
    dropped. ``candidates`` (indptr (B + 1,), sample numbers) lists, per query and in
    increasing order, the samples that can pass (a superset found by a search); None
    means every sample is weighed. ``points`` is ξ_k (M, D), ``points_t`` its transpose,
    ``outputs`` ỹ_k (M, D_out), ``largest_width_sq`` max c_k² (computed when not given).
    The features (the layout of
    :class:`~tddp.plugins.models.lwr_numerics.FeatureLayout`) are formed on the fly from
    ξ_k, ỹ_k and c_k²: reading a stored row of them costs more than computing it.
    """
    batch, dim = queries.shape
    size, size_squared = feature_sizes(dim, outputs.shape[1])
    sums = np.zeros((batch, size))
    sums_sq = np.zeros((batch, size_squared))
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    query_var = np.ascontiguousarray(query_var, dtype=np.float64)
    if candidates is None:
        paired = _can_pair(width_sq, largest_width_sq, query_var)
        _all_sums(queries, query_var, points_t, width_sq, inverse_width_sq, paired,
                  points, outputs, cut, sums, sums_sq)  # fmt: skip
    else:
        indptr, cols = candidates
        _candidate_sums(queries, query_var, points, width_sq, indptr, cols, outputs, cut,
                        sums, sums_sq)  # fmt: skip
    return sums, sums_sq


@compiled
def _all_sums(queries, query_var, points_t, width_sq, inverse_width_sq, paired,
              points, outputs, cut, sums, sums_sq):  # fmt: skip
    count = points_t.shape[1]
    row = np.empty(count)
    kept = np.empty(count, dtype=np.intp)
    weights = np.empty(count)
    for b in range(len(queries)):
        _exponent_row(queries[b], query_var[b], points_t, width_sq, inverse_width_sq, paired,
                      row)  # fmt: skip
        smallest = row.min()
        n = 0
        for k in range(count):
            excess = row[k] - smallest
            if excess <= cut:
                kept[n] = k
                weights[n] = np.exp(-0.5 * excess)
                n += 1
        _kept_sums(kept[:n], weights[:n], points, outputs, width_sq, sums[b], sums_sq[b])


@compiled
def _candidate_sums(queries, query_var, points, width_sq, indptr, cols, outputs, cut,
                    sums, sums_sq):  # fmt: skip
    dim = queries.shape[1]
    for b in range(len(queries)):
        index = cols[indptr[b] : indptr[b + 1]]
        if len(index) == 0:
            continue
        row = np.empty(len(index))
        for j in range(len(index)):
            k = index[j]
            value = 0.0
            for d in range(dim):
                diff = queries[b, d] - points[k, d]
                value += diff * diff / (width_sq[k] + query_var[b, d])
            row[j] = value
        smallest = row.min()
        kept = np.empty(len(index), dtype=np.intp)
        weights = np.empty(len(index))
        n = 0
        for j in range(len(index)):
            excess = row[j] - smallest
            if excess <= cut:
                kept[n] = index[j]
                weights[n] = np.exp(-0.5 * excess)
                n += 1
        _kept_sums(kept[:n], weights[:n], points, outputs, width_sq, sums[b], sums_sq[b])


@compiled
def _kept_sums(kept, weights, points, outputs, width_sq, sums, sums_sq):
    """sums = Σ w_k Φ_k and sums_sq = Σ w_k² Φ'_k, Φ = [1, z, upper(z zᵀ), c²], z = [ξ, ỹ].

    The second moments are two small matrix products over the gathered samples.
    """
    count, dim, out_dim = len(kept), points.shape[1], outputs.shape[1]
    joint = dim + out_dim
    z = np.empty((count, joint))
    weighted = np.empty((count, joint))
    xi = np.empty((count, dim))
    weighted_sq = np.empty((count, dim))
    total = 0.0
    total_sq = 0.0
    mean_width = 0.0
    for j in range(count):
        k = kept[j]
        w = weights[j]
        w_sq = w * w
        total += w
        total_sq += w_sq
        mean_width += w * width_sq[k]
        for i in range(dim):
            value = points[k, i]
            z[j, i] = value
            weighted[j, i] = w * value
            xi[j, i] = value
            weighted_sq[j, i] = w_sq * value
        for i in range(out_dim):
            value = outputs[k, i]
            z[j, dim + i] = value
            weighted[j, dim + i] = w * value
    _pack(total, weighted, np.dot(weighted.T, z), sums)
    sums[len(sums) - 1] = mean_width
    _pack(total_sq, weighted_sq, np.dot(weighted_sq.T, xi), sums_sq)


@compiled
def _pack(total, weighted, second, out):
    """out[:1 + n + n(n+1)/2] = [Σ w, Σ w v, upper(Σ w v vᵀ)] from the weighted rows w v."""
    size = weighted.shape[1]
    out[0] = total
    column = 1 + size
    for i in range(size):
        first = 0.0
        for j in range(len(weighted)):
            first += weighted[j, i]
        out[1 + i] = first
        for m in range(i, size):
            out[column] = second[i, m]
            column += 1
