"""Numerics of the ``lwr`` model: distances, nearest neighbours and the local fit.

Coordinates here are the model's scaled coordinates ξ = (x − centre) / scale, in which
the kernel widths c_k live. Every function is vectorised over samples and queries; the
only Python loops run over input dimensions or over chunks of queries.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Largest number of (query, sample, dimension) elements held at once by chunked loops.
CHUNK_ELEMENTS = 1 << 18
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
    points: np.ndarray,
    width_sq: np.ndarray,
    shared: bool,
    coord_bound: float,
) -> np.ndarray:
    """e_qk = Σ_d (ξ_qd − ξ_kd)² / (c_k² + σ_qd²) for all queries and samples -> (B, M).

    ``query_var`` (B, D) is zero without the expectation improvement. ``shared`` says every
    query has the same variances, which allows matrix products; they are used only when
    ``coord_bound`` (max |ξ|² over queries and samples) keeps the rounding error small.
    """
    batch = len(queries)
    inverse = 1.0 / (width_sq[:, None] + query_var[0][None, :]) if shared else None
    if shared and batch > 4 and coord_bound * inverse.max() * 1e-16 < 1e-9:
        # (q − p)ᵀ R (q − p) expanded: three BLAS products instead of B·M·D operations.
        weighted = points * inverse  # (M, D)
        out = np.square(queries) @ inverse.T
        out -= 2.0 * (queries @ weighted.T)
        out += np.einsum("md,md->m", points, weighted)[None, :]
        return np.maximum(out, 0.0, out=out)
    out = np.empty((batch, len(points)))
    chunk = max(1, CHUNK_ELEMENTS // max(1, points.size))
    for start in range(0, batch, chunk):
        stop = min(batch, start + chunk)
        diff = queries[start:stop, None, :] - points[None, :, :]
        np.square(diff, out=diff)
        if shared:
            out[start:stop] = np.einsum("bmd,md->bm", diff, inverse)
        else:
            diff /= width_sq[None, :, None] + query_var[start:stop, None, :]
            out[start:stop] = diff.sum(axis=2)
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

    Φ_k = [1, ξ_k, upper(ξ_k ξ_kᵀ), c_k², ỹ_k, ξ_k ⊗ ỹ_k, upper(ỹ_k ỹ_kᵀ)] and
    Φ²_k = [1, ξ_k, upper(ξ_k ξ_kᵀ)] (summed with squared weights, for the degrees of
    freedom of the error covariance).
    """

    def __init__(self, input_dim: int, output_dim: int):
        d, o = input_dim, output_dim
        self.input_dim, self.output_dim = d, o
        self.upper_in = np.triu_indices(d)
        self.upper_out = np.triu_indices(o)
        n_in, n_out = len(self.upper_in[0]), len(self.upper_out[0])
        self.s1 = slice(1, 1 + d)
        start = 1 + d
        self.s2 = _symmetric_index(d, start)
        start += n_in
        self.width = start
        start += 1
        self.sy = slice(start, start + o)
        start += o
        self.sxy = (start + np.arange(d * o)).reshape(d, o)
        start += d * o
        self.syy = _symmetric_index(o, start)
        self.size = start + n_out
        self.size_squared = 1 + d + n_in

    def features(self, xi: np.ndarray, width_sq: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Φ for samples ξ (n, D), c² (n,), ỹ (n, D_out) -> (n, size)."""
        n = len(xi)
        outer_in = (xi[:, :, None] * xi[:, None, :])[:, self.upper_in[0], self.upper_in[1]]
        outer_out = (y[:, :, None] * y[:, None, :])[:, self.upper_out[0], self.upper_out[1]]
        cross = (xi[:, :, None] * y[:, None, :]).reshape(n, -1)
        return np.concatenate(
            [np.ones((n, 1)), xi, outer_in, width_sq[:, None], y, cross, outer_out], axis=1
        )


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

    ``sums`` = W Φ (B, size) and ``sums_sq`` = W² Φ² (B, size_squared) with the weights
    scaled so that each query's largest is 1. Returns the prediction ỹ (B, D_out), the
    slopes dỹ/dξ (B, D_out, D) and the error covariance Q (B, D_out, D_out).

    The fit is centred on the weighted mean of the inputs, where the bias decouples: it is
    the weighted mean output and is not regularised. The ridge acts on the slopes in
    units of the kernel's mean width h (per dimension), so λ is dimensionless.
    """
    d = layout.input_dim
    s0 = sums[:, 0]
    s1 = sums[:, layout.s1]
    s2 = sums[:, layout.s2]
    sy = sums[:, layout.sy]
    sxy = sums[:, layout.sxy]
    syy = sums[:, layout.syy]
    inv_s0 = 1.0 / s0
    mean_in = s1 * inv_s0[:, None]  # weighted mean of ξ
    mean_out = sy * inv_s0[:, None]
    gram = s2 - s1[:, :, None] * mean_in[:, None, :]
    cross = sxy - s1[:, :, None] * mean_out[:, None, :]  # (B, D, D_out)
    out_scatter = syy - sy[:, :, None] * mean_out[:, None, :]
    width_sq = sums[:, layout.width] * inv_s0  # Σ w c² / Σ w
    penalty = ridge * s0[:, None] * (width_sq[:, None] + query_var)  # λ Σw h² (B, D)
    system = gram.copy()
    diag = np.arange(d)
    system[:, diag, diag] += penalty
    # Jacobi scaling keeps the solve well conditioned whatever the units.
    scale = 1.0 / np.sqrt(system[:, diag, diag])
    scaled = system * scale[:, :, None] * scale[:, None, :]
    inverse = _inverse_spd(scaled) * scale[:, :, None] * scale[:, None, :]
    slopes = inverse @ cross  # (B, D, D_out)
    offset = queries - mean_in
    prediction = mean_out + np.einsum("bd,bdo->bo", offset, slopes)
    # Weighted residual scatter Σ w (ỹ − ŷ)(ỹ − ŷ)ᵀ = C_yy − Cᵀ A⁻¹ C − βᵀ Λ β.
    residual = (
        out_scatter
        - np.einsum("bdo,bdp->bop", cross, slopes)
        - np.einsum("bdo,bd,bdp->bop", slopes, penalty, slopes)
    )
    residual = 0.5 * (residual + np.transpose(residual, (0, 2, 1)))
    floor = 1e-4 * s0
    if error_dof == "paper":
        params = d + 1
        dof = s0 * (1.0 - params / count) if count > params else floor
    else:
        # E[Σ w r rᵀ] = σ² (tr W − 2 tr(W H) + tr(Hᵀ W H)): Eq. 17's tr(W)(1 − D/M)
        # with D/M replaced by its weighted counterpart (equal to it when W = I, λ = 0).
        t0 = sums_sq[:, 0]
        t1 = sums_sq[:, layout.s1]
        t2 = sums_sq[:, layout.s2]
        gram_sq = (
            t2
            - t1[:, :, None] * mean_in[:, None, :]
            - mean_in[:, :, None] * t1[:, None, :]
            + t0[:, None, None] * mean_in[:, :, None] * mean_in[:, None, :]
        )
        product = inverse @ gram_sq
        trace = np.einsum("bii->b", product)
        trace_penalty = np.einsum("bij,bj,bji->b", inverse, penalty, product)
        dof = s0 - t0 * inv_s0 - trace - trace_penalty
    dof = np.maximum(dof, floor)
    # Rounding in the sums is of order eps·Σ w ỹ²; a jitter of that size keeps Q PSD.
    jitter = 64.0 * np.finfo(float).eps * np.einsum("bii->b", syy[:, :, :]) / dof
    error_cov = residual / dof[:, None, None]
    out_dim = layout.output_dim
    error_cov[:, np.arange(out_dim), np.arange(out_dim)] += jitter[:, None]
    return prediction, np.transpose(slopes, (0, 2, 1)), error_cov


def _inverse_spd(matrices: np.ndarray) -> np.ndarray:
    """Inverses of symmetric positive definite (B, D, D) matrices, never a LinAlgError."""
    try:
        return np.linalg.inv(matrices)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(matrices, hermitian=True)
