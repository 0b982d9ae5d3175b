"""Search of large ``lwr`` memories: the samples that can reach a relative weight τ.

Exact pruning: a sample k can only have w_k ≥ τ · max w when
|ξ_q − ξ_k|² ≤ (c_k² + max_d σ_qd²) (e* + 2 ln 1/τ), e* being any sample's exponent (the
nearest few give a tight one). Two ways find those samples:

- ball queries on KD trees, one per band of similar kernel widths (four bands per
  factor of two), each with the band's largest width: cheap where balls are small
  (few dimensions);
- one pass over every sample with the bound itself, in single precision with a wide
  margin: cheaper where balls hold many samples (many dimensions), since walking a tree
  there visits most of its nodes.

The search switches to the pass once ball queries return more than ``SCREEN_FRACTION``
of the samples. Either way the candidates' exponents are then computed exactly, and
only weights ≥ τ times the query's largest are kept, so both give the same weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from tddp.plugins.models.lwr_numerics import paired_exponents

#: Width bands per factor of two in c.
BANDS_PER_OCTAVE = 4
#: A width band with fewer samples than this gets no tree; its samples are always weighed.
BAND_TREE_MIN = 64
#: When ball queries return more than this share of the samples, screen all samples.
SCREEN_FRACTION = 0.01


@dataclass
class Points:
    """The derived sample arrays a search reads (scaled coordinates and widths)."""

    xi: np.ndarray  # (M, D)
    xi_t: np.ndarray  # (D, M)
    width_sq: np.ndarray  # (M,)
    inverse_width_sq: np.ndarray  # (M,)
    square_norms: np.ndarray  # (M,)
    coord_bound: float  # max |ξ|²
    _single: tuple | None = None

    def single(self) -> tuple:
        """Single-precision copies for the screening pass."""
        if self._single is None:
            xi_t = self.xi_t.astype(np.float32)
            self._single = (xi_t, np.square(xi_t).sum(axis=0),
                            self.width_sq.astype(np.float32),
                            self.inverse_width_sq.astype(np.float32))  # fmt: skip
        return self._single


class Search:
    """KD trees over the samples at build time; later samples are weighed for every query."""

    def __init__(self, points: Points, screen: bool = False):
        count = len(points.xi)
        self.tree = cKDTree(points.xi)
        band = np.floor(BANDS_PER_OCTAVE * 0.5 * np.log2(points.width_sq)).astype(np.intp)
        order = np.argsort(band, kind="stable")
        _, starts = np.unique(band[order], return_index=True)
        self.bands, loose = [], []
        for members in np.split(order, starts[1:]):
            if len(members) >= BAND_TREE_MIN:
                tree = cKDTree(points.xi[members])
                self.bands.append((tree, members, float(points.width_sq[members].max())))
            else:
                loose.append(members)
        self.loose = np.sort(np.concatenate(loose)) if loose else np.zeros(0, dtype=np.intp)
        self.built = count
        self.screen = screen  # ball queries have been returning many samples

    def extend(self, old: int, count: int) -> bool:
        """Take samples old..count as loose ones; False when the trees should be rebuilt.

        Widths only shrink as samples arrive, so a band's largest width still bounds its
        members and the trees stay exact.
        """
        self.loose = np.concatenate([self.loose, np.arange(old, count)])
        return len(self.loose) <= max(4 * BAND_TREE_MIN, count // 16)

    def weights(
        self, points: Points, queries: np.ndarray, variance: np.ndarray, threshold: float
    ) -> tuple[sparse.csr_array, sparse.csr_array]:
        """Sparse (B, M) weights (largest 1 per query) and their squares, below τ dropped."""
        batch, count = len(queries), len(points.xi)
        every = np.arange(batch)
        near = min(4, self.built)
        _, nearest = self.tree.query(queries, k=near)
        best = paired_exponents(queries, variance, points.xi, points.width_sq,
                                np.repeat(every, near), nearest.reshape(-1))  # fmt: skip
        cut = 2.0 * math.log(1.0 / threshold)
        reach = best.reshape(batch, near).min(axis=1) + cut
        max_var = variance.max(axis=1)
        if self.screen:
            rows, cols = _screen(points, queries, max_var, reach)
        else:
            rows, cols = self._balls(queries, max_var, reach)
            self.screen = len(rows) > SCREEN_FRACTION * batch * count
        # Both searches give pairs sorted by query, then sample; every query has some.
        exponents = paired_exponents(queries, variance, points.xi, points.width_sq, rows, cols)
        indptr = np.zeros(batch + 1, dtype=np.intp)
        np.cumsum(np.bincount(rows, minlength=batch), out=indptr[1:])
        sizes = np.diff(indptr)
        if sizes.all():
            exponents -= np.repeat(np.minimum.reduceat(exponents, indptr[:-1]), sizes)
        else:  # cannot happen (the nearest samples always pass); kept for safety
            smallest = np.full(batch, np.inf)
            np.minimum.at(smallest, rows, exponents)
            exponents -= smallest[rows]
        keep = exponents <= cut
        rows, cols = rows[keep], cols[keep]
        weights = np.exp(-0.5 * exponents[keep])
        np.cumsum(np.bincount(rows, minlength=batch), out=indptr[1:])
        shape = (batch, count)
        return (sparse.csr_array((weights, cols, indptr), shape=shape),
                sparse.csr_array((np.square(weights), cols, indptr), shape=shape))  # fmt: skip

    def _balls(self, queries, max_var, reach):
        """(query, sample) pairs from ball queries on each width band's tree, sorted."""
        batch = len(queries)
        every = np.arange(batch)
        rows = [np.repeat(every, len(self.loose))]
        cols = [np.tile(self.loose, batch)]
        for tree, index, band_width_sq in self.bands:
            radius = np.sqrt((band_width_sq + max_var) * reach)
            found = tree.query_ball_point(queries, radius, return_sorted=False)
            lengths = np.fromiter(map(len, found), dtype=np.intp, count=batch)
            flat = np.concatenate([np.asarray(f, dtype=np.intp) for f in found if f] or [[]])
            rows.append(np.repeat(every, lengths))
            cols.append(index[flat.astype(np.intp)])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        order = np.lexsort((cols, rows))
        return rows[order], cols[order]


def _screen(points: Points, queries, max_var, reach):
    """(query, sample) pairs from one bounding pass over all samples, sorted."""
    count = len(points.xi)
    size = points.coord_bound + float(np.square(queries).sum(axis=1).max())
    if 4.0 * size * float(points.inverse_width_sq.max()) * 6e-8 < 0.01:
        xi_t, norms, width_sq, inverse_width_sq = points.single()
        dtype = np.float32
    else:  # coordinates too large next to the widths for single precision
        xi_t, norms = points.xi_t, points.square_norms
        width_sq, inverse_width_sq = points.width_sq, points.inverse_width_sq
        dtype = np.float64
    rows, cols = [], []
    chunk = max(1, (1 << 20) // count)
    for start in range(0, len(queries), chunk):
        stop = start + chunk
        q = queries[start:stop].astype(dtype)
        dist = q @ xi_t
        dist *= -2.0
        dist += norms[None, :]
        dist += np.square(q).sum(axis=1)[:, None]
        if max_var[start:stop].any():
            dist /= width_sq[None, :] + max_var[start:stop, None]
        else:
            dist *= inverse_width_sq[None, :]
        bound = (reach[start:stop] * (1.0 + 1e-3) + 0.05).astype(dtype)  # margin ≫ rounding
        if len(q) == 1:
            hit_col = np.flatnonzero(dist[0] <= bound[0])
            hit_row = np.zeros(len(hit_col), dtype=np.intp)
        else:
            hit_row, hit_col = np.nonzero(dist <= bound[:, None])
        rows.append(hit_row + start)
        cols.append(hit_col)
    return np.concatenate(rows), np.concatenate(cols)
