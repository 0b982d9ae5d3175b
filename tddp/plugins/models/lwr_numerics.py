"""Numerics of the ``lwr`` model: distances, nearest neighbours and the feature layout.

Coordinates here are the model's scaled coordinates ξ = (x − centre) / scale, in which
the kernel widths c_k live. Every function is vectorised over samples and queries; the
only Python loops run over input dimensions or over chunks of queries.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Largest number of (query, sample, dimension) elements held at once by chunked loops.
CHUNK_ELEMENTS = 1 << 14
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
    """|a_i − b_i|² for a, b (n, D) -> (n,), bitwise equal to ``squared_distances``."""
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
        self.size, self.size_squared = feature_sizes(d, o)
        self.width = self.size - 1
        self.upper_in = np.triu_indices(d)
        self.scatter_in = _symmetric_index(d, 1 + d)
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


def feature_sizes(input_dim: int, output_dim: int) -> tuple[int, int]:
    """Lengths of Φ = [1, z, upper(z zᵀ), c²] and Φ' = [1, ξ, upper(ξ ξᵀ)]."""
    joint = input_dim + output_dim
    return 2 + joint + joint * (joint + 1) // 2, 1 + input_dim + input_dim * (input_dim + 1) // 2


def _symmetric_index(dim: int, start: int) -> np.ndarray:
    """(dim, dim) column numbers of a symmetric matrix stored as its upper triangle."""
    index = np.empty((dim, dim), dtype=np.intp)
    rows, cols = np.triu_indices(dim)
    index[rows, cols] = start + np.arange(len(rows))
    index[cols, rows] = index[rows, cols]
    return index
