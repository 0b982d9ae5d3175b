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
#: Largest |log10| of a product of kernel variances Π_g (c_k² + σ_g²) taken with one
#: division; the rest of the range leaves room for exponents up to 1e100.
PRODUCT_LIMIT = 200.0
#: Samples per block of the one-division loop (its running sums stay in the L1 cache).
BLOCK = 256


def kernel_exponents(
    queries: np.ndarray,
    query_var: np.ndarray,
    points_t: np.ndarray,
    width_sq: np.ndarray,
    inverse_width_sq: np.ndarray,
    width_range: np.ndarray | None = None,
) -> np.ndarray:
    """e (B, M) for queries ξ_q (B, D) with variances σ² (B, D) and samples ξ_k.

    ``points_t`` is ξ_k transposed (D, M); ``width_sq`` c_k² (M,), ``inverse_width_sq``
    1 / c_k² (M,) and ``width_range`` (min c_k², max c_k²) (computed when not given). A
    query whose variances are all zero costs no division at all.
    """
    out = np.empty((len(queries), points_t.shape[1]))
    _exponents(
        np.ascontiguousarray(queries, dtype=np.float64),
        np.ascontiguousarray(query_var, dtype=np.float64),
        points_t,
        width_sq,
        inverse_width_sq,
        _width_range(width_sq, width_range),
        out,
    )
    return out


def log_weights(
    queries: np.ndarray,
    query_var: np.ndarray,
    points_t: np.ndarray,
    width_sq: np.ndarray,
    inverse_width_sq: np.ndarray,
    width_range: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """−½ (e_qk − min_k e_qk) (B, M): the log of the weights scaled to a largest of 1.

    ``out`` (B, M), C-contiguous float64, receives them when given (a buffer reused
    across chunks of queries), else a new array does.
    """
    shape = (len(queries), points_t.shape[1])
    if out is None:
        out = np.empty(shape)
    elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float64 array {shape}, got {out.shape}")
    _log_weights(
        np.ascontiguousarray(queries, dtype=np.float64),
        np.ascontiguousarray(query_var, dtype=np.float64),
        points_t,
        width_sq,
        inverse_width_sq,
        _width_range(width_sq, width_range),
        out,
    )
    return out


def _width_range(width_sq, width_range) -> np.ndarray:
    if width_range is None:
        return np.array([width_sq.min(), width_sq.max()], dtype=np.float64)
    return np.asarray(width_range, dtype=np.float64)


@compiled
def _exponents(queries, query_var, points_t, width_sq, inverse_width_sq, width_range, out):
    for b in range(len(queries)):
        _exponent_row(queries[b], query_var[b], points_t, width_sq, inverse_width_sq,
                      width_range, out[b])  # fmt: skip


@compiled
def _log_weights(queries, query_var, points_t, width_sq, inverse_width_sq, width_range, out):
    for b in range(len(queries)):
        row = out[b]
        _exponent_row(queries[b], query_var[b], points_t, width_sq, inverse_width_sq,
                      width_range, row)  # fmt: skip
        smallest = _smallest(row)
        for k in range(len(row)):
            row[k] = -0.5 * (row[k] - smallest)


@compiled
def _exponent_row(query, query_var, points_t, width_sq, inverse_width_sq, width_range, row):
    """row ← e_k (M,) of one query against every sample.

    Dimensions that share a variance share one kernel variance c_k² + σ_g², so their
    squared differences are added before dividing. The G groups' terms are then combined
    over one denominator, Σ_g s_g / x_g = N / Π_g x_g with N built by N ← N x_g + s_g Π,
    which costs one division per sample instead of one per dimension (all terms are
    positive, so nothing cancels). Where Π_g x_g could leave the floating-point range, the
    dimensions are divided in pairs, or one by one.
    """
    dim = len(query)
    count = points_t.shape[1]
    # Groups of equal variance: members[starts[g]:starts[g + 1]], variance group_var[g].
    members = np.empty(dim, dtype=np.intp)
    starts = np.zeros(dim + 1, dtype=np.intp)
    group_var = np.empty(dim)
    assigned = np.zeros(dim, dtype=np.bool_)
    groups = 0
    filled = 0
    for d in range(dim):
        if assigned[d]:
            continue
        group_var[groups] = query_var[d]
        for e in range(d, dim):
            if not assigned[e] and query_var[e] == query_var[d]:
                assigned[e] = True
                members[filled] = e
                filled += 1
        groups += 1
        starts[groups] = filled
    if groups == 1 and group_var[0] == 0.0:  # |ξ_q − ξ_k|² / c_k²
        for k in range(count):
            row[k] = 0.0
        for d in range(dim):
            qd = query[d]
            pd = points_t[d]
            for k in range(count):
                diff = qd - pd[k]
                row[k] += diff * diff
        for k in range(count):
            row[k] *= inverse_width_sq[k]
        return
    low = width_range[0] + group_var[:groups].min()
    high = width_range[1] + group_var[:groups].max()
    if low > 0.0 and groups * max(abs(np.log10(low)), abs(np.log10(high))) < PRODUCT_LIMIT:
        _one_division_row(query, points_t, width_sq, members, starts, group_var, groups, row)
        return
    for k in range(count):
        row[k] = 0.0
    d = 0
    if high < PAIRING_LIMIT:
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


@compiled
def _one_division_row(query, points_t, width_sq, members, starts, group_var, groups, row):
    """row ← Σ_g s_g / (c_k² + σ_g²) with one division per sample, in blocks of samples."""
    count = points_t.shape[1]
    numerator = np.empty(BLOCK)
    product = np.empty(BLOCK)
    squares = np.empty(BLOCK)
    for start in range(0, count, BLOCK):
        n = min(BLOCK, count - start)
        for j in range(n):
            numerator[j] = 0.0
            product[j] = 1.0
        for g in range(groups):
            for j in range(n):
                squares[j] = 0.0
            for m in range(starts[g], starts[g + 1]):
                d = members[m]
                qd = query[d]
                pd = points_t[d, start : start + n]
                for j in range(n):
                    diff = qd - pd[j]
                    squares[j] += diff * diff
            vg = group_var[g]
            widths = width_sq[start : start + n]
            for j in range(n):
                x = widths[j] + vg
                numerator[j] = numerator[j] * x + squares[j] * product[j]
                product[j] *= x
        out = row[start : start + n]
        for j in range(n):
            out[j] = numerator[j] / product[j]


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
    width_range: np.ndarray | None = None,
    rows: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted feature sums W Φ (B, F) and W² Φ' (B, F') over the significant samples.

    A sample's weight is exp(−(e_k − min e) / 2); weights with e_k − min e > ``cut`` are
    dropped. ``candidates`` (indptr (B + 1,), sample numbers) lists, per query and in
    increasing order, the samples that can pass (a superset found by a search); None
    means every sample is weighed. ``points`` is ξ_k (M, D), ``points_t`` its transpose,
    ``outputs`` ỹ_k (M, D_out), ``width_range`` (min c_k², max c_k²) and ``rows`` the
    packed sample rows of ``sample_rows`` (both computed when not given).
    The features (the layout of
    ``FeatureLayout``) are formed on the fly from
    ξ_k, ỹ_k and c_k²: reading a stored row of them costs more than computing it.
    """
    batch, dim = queries.shape
    size, size_squared = feature_sizes(dim, outputs.shape[1])
    sums = np.zeros((batch, size))
    sums_sq = np.zeros((batch, size_squared))
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    query_var = np.ascontiguousarray(query_var, dtype=np.float64)
    if rows is None:
        rows = sample_rows(points, outputs, width_sq)
    if candidates is None:
        _all_sums(queries, query_var, points_t, width_sq, inverse_width_sq,
                  _width_range(width_sq, width_range), rows, cut, sums, sums_sq)  # fmt: skip
    else:
        indptr, cols = candidates
        _candidate_sums(queries, query_var, rows, indptr, cols, cut, sums, sums_sq)
    return sums, sums_sq


def sample_rows(points: np.ndarray, outputs: np.ndarray, width_sq: np.ndarray) -> np.ndarray:
    """[ξ_k, ỹ_k, c_k²] (M, D + D_out + 1), one row per sample.

    The pruned sums gather the kept samples in no regular order; with a sample's values in
    one row, each costs one or two cache lines instead of three scattered reads.
    """
    return np.ascontiguousarray(np.column_stack([points, outputs, width_sq]), dtype=np.float64)


@compiled
def _all_sums(queries, query_var, points_t, width_sq, inverse_width_sq, width_range,
              rows, cut, sums, sums_sq):  # fmt: skip
    count, dim = points_t.shape[1], points_t.shape[0]
    row = np.empty(count)
    kept = np.empty(count, dtype=np.intp)
    weights = np.empty(count)
    for b in range(len(queries)):
        _exponent_row(queries[b], query_var[b], points_t, width_sq, inverse_width_sq,
                      width_range, row)  # fmt: skip
        # Gather first, exponentiate after: the exponentials then run without branches.
        smallest = _smallest(row)
        n = 0
        for k in range(count):  # branch-free: most samples fail the test, unpredictably
            kept[n] = k
            n += row[k] - smallest <= cut
        for j in range(n):
            weights[j] = np.exp(-0.5 * (row[kept[j]] - smallest))
        _kept_sums(kept[:n], weights[:n], rows, dim, sums[b], sums_sq[b])


@compiled
def _candidate_sums(queries, query_var, rows, indptr, cols, cut, sums, sums_sq):
    dim = queries.shape[1]
    width_column = rows.shape[1] - 1
    for b in range(len(queries)):
        index = cols[indptr[b] : indptr[b + 1]]
        if len(index) == 0:
            continue
        row = np.empty(len(index))
        for j in range(len(index)):
            sample = rows[index[j]]
            value = 0.0
            for d in range(dim):
                diff = queries[b, d] - sample[d]
                value += diff * diff / (sample[width_column] + query_var[b, d])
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
        _kept_sums(kept[:n], weights[:n], rows, dim, sums[b], sums_sq[b])


@compiled
def _smallest(values):
    """min(values) for a non-empty array without NaN.

    Four running minima instead of one: each comparison then waits for the one four
    elements back, not for the previous one (numba's own min is a single chain).
    """
    count = len(values)
    a = b = c = d = values[0]
    k = 0
    while k + 3 < count:
        if values[k] < a:
            a = values[k]
        if values[k + 1] < b:
            b = values[k + 1]
        if values[k + 2] < c:
            c = values[k + 2]
        if values[k + 3] < d:
            d = values[k + 3]
        k += 4
    while k < count:
        if values[k] < a:
            a = values[k]
        k += 1
    return min(min(a, b), min(c, d))


#: Kept samples gathered per block of the pruned sums (the block stays in the L1/L2 cache).
GATHER_BLOCK = 512


@compiled
def _kept_sums(kept, weights, rows, dim, sums, sums_sq):
    """sums = Σ w_k Φ_k and sums_sq = Σ w_k² Φ'_k, Φ = [1, z, upper(z zᵀ), c²], z = [ξ, ỹ].

    ``rows`` are the packed samples [ξ, ỹ, c²]. The kept samples are gathered in blocks;
    each block's second moments are two small matrix products.
    """
    count, joint = len(kept), rows.shape[1] - 1
    z = np.empty((GATHER_BLOCK, joint))
    weighted = np.empty((GATHER_BLOCK, joint))
    weighted_sq = np.empty((GATHER_BLOCK, dim))
    second = np.zeros((joint, joint))
    second_sq = np.zeros((dim, joint))  # its first dim columns are Σ w² ξ ξᵀ
    first = np.zeros(joint)
    first_sq = np.zeros(dim)
    total = 0.0
    total_sq = 0.0
    mean_width = 0.0
    for start in range(0, count, GATHER_BLOCK):
        n = min(GATHER_BLOCK, count - start)
        for j in range(n):
            sample = rows[kept[start + j]]
            w = weights[start + j]
            w_sq = w * w
            total += w
            total_sq += w_sq
            mean_width += w * sample[joint]
            for i in range(joint):
                value = sample[i]
                z[j, i] = value
                weighted[j, i] = w * value
                first[i] += w * value
            for i in range(dim):
                weighted_sq[j, i] = w_sq * sample[i]
                first_sq[i] += w_sq * sample[i]
        second += np.dot(weighted[:n].T, z[:n])
        second_sq += np.dot(weighted_sq[:n].T, z[:n])  # contiguous operands for BLAS
    _pack(total, first, second, sums)
    sums[len(sums) - 1] = mean_width
    _pack(total_sq, first_sq, second_sq, sums_sq)


@compiled
def _pack(total, first, second, out):
    """out[:1 + n + n(n+1)/2] = [Σ w, Σ w v, upper(Σ w v vᵀ)]."""
    size = len(first)
    out[0] = total
    column = 1 + size
    for i in range(size):
        out[1 + i] = first[i]
        for m in range(i, size):
            out[column] = second[i, m]
            column += 1
