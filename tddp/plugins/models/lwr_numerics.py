"""Numerics of the ``lwr`` model: distances, nearest neighbours and the local fit.

Coordinates here are the model's scaled coordinates ξ = (x − centre) / scale, in which
the kernel widths c_k live. Every function is vectorised over samples and queries; the
only Python loops run over input dimensions or over chunks of queries.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Largest number of (query, sample, dimension) elements held at once by chunked loops.
CHUNK_ELEMENTS = 1 << 14
#: Relative size of the rounding in the weighted sums, added to Q's diagonal.
JITTER = 64.0 * np.finfo(float).eps
#: Above this many pairs, nearest neighbours of a batch of new samples come from a tree.
EXACT_PAIRS_LIMIT = 1 << 24


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a_i − b_j|² for a (n, D), b (m, D) -> (n, m).

    Accumulated dimension by dimension in a fixed order, so that a pair's value does
    not depend on which side it is on or on the batch it was computed in (the model
    built from M samples at once must equal the one built one sample at a time).
    """
    out = np.square(a[:, None, 0] - b[None, :, 0])
    for d in range(1, a.shape[1]):
        out += np.square(a[:, None, d] - b[None, :, d])
    return out


def paired_squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a_i − b_i|² for a, b (n, D) -> (n,), bitwise equal to :func:`squared_distances`."""
    out = np.square(a[:, 0] - b[:, 0])
    for d in range(1, a.shape[1]):
        out += np.square(a[:, d] - b[:, d])
    return out


def nearest_squared(points: np.ndarray) -> np.ndarray:
    """Squared distance of each point (M, D) to its nearest other point; inf if M = 1."""
    count = len(points)
    if count < 2:
        return np.full(count, np.inf)
    if count * count <= EXACT_PAIRS_LIMIT:
        return _nearest_to(points, points, exclude_offset=0)
    # A tree finds the neighbour; its distance is recomputed with the exact formula.
    _, index = cKDTree(points).query(points, k=2)
    own = np.arange(count)
    other = np.where(index[:, 0] != own, index[:, 0], index[:, 1])
    return paired_squared_distances(points, points[other])


def _nearest_to(queries: np.ndarray, points: np.ndarray, exclude_offset: int) -> np.ndarray:
    """min_j |q_i − p_j|² with j ≠ i + exclude_offset (the query itself among the points)."""
    count = len(queries)
    out = np.empty(count)
    chunk = max(1, CHUNK_ELEMENTS // max(1, len(points)))
    for start in range(0, count, chunk):
        stop = min(count, start + chunk)
        block = squared_distances(queries[start:stop], points)
        rows = np.arange(stop - start)
        block[rows, rows + start + exclude_offset] = np.inf
        out[start:stop] = block.min(axis=1)
    return out


def update_nearest(points: np.ndarray, nearest: np.ndarray, old: int) -> np.ndarray:
    """Nearest-neighbour squared distances after appending points[old:] to points[:old].

    ``nearest`` (old,) holds the values for the first ``old`` points; returns (M,).
    Widths only shrink when a closer point arrives, as in the authors' code.
    """
    count = len(points)
    new = count - old
    if old == 0 or new * count > EXACT_PAIRS_LIMIT:
        return nearest_squared(points)
    fresh = points[old:]
    block = squared_distances(fresh, points)  # (new, M)
    rows = np.arange(new)
    block[rows, rows + old] = np.inf
    out = np.empty(count)
    out[old:] = block.min(axis=1)
    out[:old] = np.minimum(nearest, block[:, :old].min(axis=0))
    return out


def query_exponents(
    queries: np.ndarray,
    query_var: np.ndarray,
    points_t: np.ndarray,
    width_sq: np.ndarray,
    inverse_width_sq: np.ndarray,
    square_norms: np.ndarray,
    sample_bound: float,
) -> np.ndarray:
    """e_qk = Σ_d (ξ_qd − ξ_kd)² / (c_k² + σ_qd²) for all queries and samples -> (B, M).

    ``points_t`` is ξ transposed (D, M), so that every elementwise operation runs along M.
    ``query_var`` (B, D) is zero without the expectation improvement. Where every query
    has the same variances, |q − p|² is expanded into matrix products; that is done only
    when the coordinates' size (``sample_bound`` = max |ξ|² over the samples) keeps the
    rounding small.
    """
    batch = len(queries)
    first = query_var[0]

    def expansion_is_accurate(largest_inverse: float) -> bool:
        bound = sample_bound + float(np.square(queries).sum(axis=1).max())
        return bound * largest_inverse * 1e-16 < 1e-9

    shared = batch == 1 or bool((query_var == first).all())
    if shared and not first.any():
        # Isotropic kernels: |q − p|² / c².
        if batch > 4 and expansion_is_accurate(inverse_width_sq.max()):
            out = queries @ points_t
            out *= -2.0
            out += square_norms[None, :]
            out += np.square(queries).sum(axis=1)[:, None]
            np.maximum(out, 0.0, out=out)
        else:
            out = np.empty((batch, points_t.shape[1]))
            for row in range(batch):  # over queries; batch ≤ 4 or far-away coordinates
                diff = points_t - queries[row, :, None]
                np.square(diff, out=diff)
                diff.sum(axis=0, out=out[row])
        out *= inverse_width_sq[None, :]
        return out
    if shared:
        inverse_t = 1.0 / (width_sq[None, :] + first[:, None])  # (D, M)
        if batch > 4 and expansion_is_accurate(inverse_t.max()):
            # (q − p)ᵀ R (q − p) expanded: three BLAS products instead of B·M·D operations.
            weighted_t = points_t * inverse_t
            out = np.square(queries) @ inverse_t
            out -= 2.0 * (queries @ weighted_t)
            out += (points_t * weighted_t).sum(axis=0)[None, :]
            return np.maximum(out, 0.0, out=out)
        if batch <= 4:
            out = np.empty((batch, points_t.shape[1]))
            for row in range(batch):
                diff = points_t - queries[row, :, None]
                np.square(diff, out=diff)
                diff *= inverse_t
                diff.sum(axis=0, out=out[row])
            return out
    # One (chunk, M) plane per input dimension keeps the temporaries in cache.
    out = np.zeros((batch, points_t.shape[1]))
    chunk = max(1, CHUNK_ELEMENTS // max(1, points_t.shape[1]))
    term = np.empty((min(chunk, batch), points_t.shape[1]))
    denominator = np.empty_like(term)
    for start in range(0, batch, chunk):
        stop = min(batch, start + chunk)
        acc = out[start:stop]
        part, den = term[: stop - start], denominator[: stop - start]
        for d in range(len(points_t)):
            np.subtract(queries[start:stop, d, None], points_t[None, d], out=part)
            np.square(part, out=part)
            if shared:
                part *= inverse_t[None, d]
            else:
                np.add(width_sq[None, :], query_var[start:stop, d, None], out=den)
                part /= den
            acc += part
    return out


def paired_exponents(
    queries: np.ndarray,
    query_var: np.ndarray,
    points: np.ndarray,
    width_sq: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
) -> np.ndarray:
    """e for the (query row, sample col) pairs only -> (n_pairs,)."""
    diff = queries[rows] - points[cols]
    np.square(diff, out=diff)
    diff /= width_sq[cols][:, None] + query_var[rows]
    return diff.sum(axis=1)


class FeatureLayout:
    """Columns of the per-sample feature rows whose weighted sums give the local fit.

    With z_k = [ξ_k, ỹ_k] (D + D_out), Φ_k = [1, z_k, upper(z_k z_kᵀ), c_k²]; the first
    ``size_squared`` columns [1, ξ_k, upper(ξ_k ξ_kᵀ)] of Φ'_k = [1, ξ_k, upper(ξ_k ξ_kᵀ)]
    are summed with squared weights, for the degrees of freedom of the error covariance.
    """

    def __init__(self, input_dim: int, output_dim: int):
        d, o = input_dim, output_dim
        self.input_dim, self.output_dim = d, o
        joint = d + o
        self.upper = np.triu_indices(joint)
        self.moment = slice(1, 1 + joint)
        self.scatter = _symmetric_index(joint, 1 + joint)
        self.width = 1 + joint + len(self.upper[0])
        self.size = self.width + 1
        self.upper_in = np.triu_indices(d)
        self.scatter_in = _symmetric_index(d, 1 + d)
        self.size_squared = 1 + d + len(self.upper_in[0])
        self.out_diag_columns = self.scatter[d + np.arange(o), d + np.arange(o)]

    def features(self, xi: np.ndarray, width_sq: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Φ for samples ξ (n, D), c² (n,), ỹ (n, D_out) -> (n, size)."""
        n = len(xi)
        z = np.concatenate([xi, y], axis=1)
        outer = (z[:, :, None] * z[:, None, :])[:, self.upper[0], self.upper[1]]
        return np.concatenate([np.ones((n, 1)), z, outer, width_sq[:, None]], axis=1)

    def features_squared(self, xi: np.ndarray) -> np.ndarray:
        """Φ' for samples ξ (n, D) -> (n, size_squared)."""
        outer = (xi[:, :, None] * xi[:, None, :])[:, self.upper_in[0], self.upper_in[1]]
        return np.concatenate([np.ones((len(xi), 1)), xi, outer], axis=1)


def _symmetric_index(dim: int, start: int) -> np.ndarray:
    """(dim, dim) column numbers of a symmetric matrix stored as its upper triangle."""
    index = np.empty((dim, dim), dtype=np.intp)
    rows, cols = np.triu_indices(dim)
    index[rows, cols] = start + np.arange(len(rows))
    index[cols, rows] = index[rows, cols]
    return index


def local_fit(
    sums: np.ndarray,
    sums_sq: np.ndarray,
    layout: FeatureLayout,
    queries: np.ndarray,
    query_var: np.ndarray,
    ridge: float,
    count: int,
    error_dof: str,
):
    """The weighted local linear fit (Eq. 15–17) at B queries from the weighted sums.

    ``sums`` = W Φ (B, size) and ``sums_sq`` = W² Φ' (B, size_squared) with the weights
    scaled so that each query's largest is 1. Returns the prediction ỹ (B, D_out), the
    slopes dỹ/dξ (B, D_out, D) and the error covariance Q (B, D_out, D_out).

    The fit is centred on the weighted mean of the inputs, where the bias decouples: it is
    the weighted mean output and is not regularised. The ridge acts on the slopes in
    units of the kernel's mean width h (per dimension), so λ is dimensionless.
    """
    d = layout.input_dim
    s0 = sums[:, 0]
    inv_s0 = 1.0 / s0
    moment = sums[:, layout.moment]  # Σ w z
    mean = moment * inv_s0[:, None]  # weighted means of ξ and ỹ
    # Weighted scatter of z about its weighted mean: [[G, C], [Cᵀ, C_yy]].
    scatter = sums[:, layout.scatter]
    scatter -= moment[:, :, None] * mean[:, None, :]
    gram, cross, out_scatter = scatter[:, :d, :d], scatter[:, :d, d:], scatter[:, d:, d:]
    mean_in, mean_out = mean[:, :d], mean[:, d:]
    width_sq = sums[:, layout.width] * inv_s0  # Σ w c² / Σ w
    penalty = (ridge * s0)[:, None] * (width_sq[:, None] + query_var)  # λ Σw h² (B, D)
    system = gram.copy()
    system_diag = system.reshape(len(s0), -1)[:, :: d + 1]  # a writable view
    system_diag += penalty
    # Jacobi scaling keeps the inverse accurate whatever the units.
    scale = 1.0 / np.sqrt(system_diag)
    outer_scale = scale[:, :, None] * scale[:, None, :]
    inverse = _inverse_spd(system * outer_scale)
    inverse *= outer_scale
    slopes = inverse @ cross  # (B, D, D_out)
    offset = (queries - mean_in)[:, None, :]
    prediction = mean_out + (offset @ slopes)[:, 0, :]
    # Weighted residual scatter Σ w (ỹ − ŷ)(ỹ − ŷ)ᵀ = C_yy − Cᵀ A⁻¹ C − βᵀ Λ β.
    slopes_t = np.swapaxes(slopes, 1, 2)
    residual = out_scatter - slopes_t @ (cross + penalty[:, :, None] * slopes)
    residual += np.swapaxes(residual, 1, 2)
    residual *= 0.5
    floor = 1e-4 * s0
    if error_dof == "paper":
        params = d + 1
        dof = s0 * (1.0 - params / count) if count > params else floor
    else:
        # E[Σ w r rᵀ] = σ² (tr W − 2 tr(W H) + tr(Hᵀ W H)): Eq. 17's tr(W)(1 − D/M)
        # with D/M replaced by its weighted counterpart (equal to it when W = I, λ = 0).
        # With A = G + Λ and G'' = Σ w² v vᵀ: dof = Σw − Σw²/Σw − tr(K G''), where
        # K = A⁻¹ + A⁻¹ Λ A⁻¹; G'' is expanded about the weighted mean m.
        t0 = sums_sq[:, 0]
        t1 = sums_sq[:, 1 : 1 + d, None]
        kernel = inverse + (inverse * penalty[:, None, :]) @ inverse
        k_mean = kernel @ mean_in[:, :, None]
        traces = (kernel * sums_sq[:, layout.scatter_in]).sum(axis=(1, 2))
        traces += (mean_in[:, None, :] @ (t0[:, None, None] * k_mean - 2.0 * (kernel @ t1)))[
            :, 0, 0
        ]
        dof = s0 - t0 * inv_s0 - traces
    dof = np.maximum(dof, floor)
    # Rounding in the sums is of order eps·Σ w ỹ²; a jitter of that size keeps Q PSD.
    total = sums[:, layout.out_diag_columns].sum(axis=1)
    residual /= dof[:, None, None]
    o = layout.output_dim
    residual.reshape(len(s0), -1)[:, :: o + 1] += (JITTER * total / dof)[:, None]
    return prediction, slopes_t, residual


def local_fit_one(
    sums: np.ndarray,
    sums_sq: np.ndarray,
    layout: FeatureLayout,
    query: np.ndarray,
    query_var: np.ndarray,
    ridge: float,
    count: int,
    error_dof: str,
):
    """:func:`local_fit` for one query (sums (size,), sums_sq (size_squared,), query (D,)).

    The same arithmetic on 1-D and 2-D arrays and Python floats: a single query is
    dominated by per-operation overhead, which this roughly halves. Returns arrays with
    a batch axis of 1, as :func:`local_fit` does.
    """
    d = layout.input_dim
    s0 = float(sums[0])
    inv_s0 = 1.0 / s0
    moment = sums[layout.moment]
    mean = moment * inv_s0
    scatter = sums[layout.scatter]
    scatter -= np.multiply.outer(moment, mean)
    gram, cross, out_scatter = scatter[:d, :d], scatter[:d, d:], scatter[d:, d:]
    mean_in, mean_out = mean[:d], mean[d:]
    penalty = (ridge * s0) * (float(sums[layout.width]) * inv_s0 + query_var)
    system = gram.copy()
    system_diag = system.reshape(-1)[:: d + 1]
    system_diag += penalty
    scale = 1.0 / np.sqrt(system_diag)
    outer_scale = np.multiply.outer(scale, scale)
    inverse = _inverse_spd(system * outer_scale)
    inverse *= outer_scale
    slopes = inverse @ cross
    prediction = mean_out + (query - mean_in) @ slopes
    residual = out_scatter - slopes.T @ (cross + penalty[:, None] * slopes)
    residual += residual.T
    residual *= 0.5
    floor = 1e-4 * s0
    if error_dof == "paper":
        params = d + 1
        dof = s0 * (1.0 - params / count) if count > params else floor
    else:
        t0 = float(sums_sq[0])
        kernel = inverse + (inverse * penalty) @ inverse
        k_mean = kernel @ mean_in
        trace = float((kernel * sums_sq[layout.scatter_in]).sum())
        trace += float(mean_in @ (t0 * k_mean - 2.0 * (kernel @ sums_sq[1 : 1 + d])))
        dof = s0 - t0 * inv_s0 - trace
    dof = max(dof, floor)
    total = float(sums[layout.out_diag_columns].sum())
    residual /= dof
    residual.reshape(-1)[:: layout.output_dim + 1] += JITTER * total / dof
    return prediction[None], slopes.T[None], residual[None]


def _inverse_spd(matrices: np.ndarray) -> np.ndarray:
    """Inverses of symmetric positive definite (B, D, D) matrices, never a LinAlgError."""
    try:
        return np.linalg.inv(matrices)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(matrices, hermitian=True)
