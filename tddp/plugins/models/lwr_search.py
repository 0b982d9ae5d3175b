"""Search of large ``lwr`` memories: the samples that can reach a relative weight τ.

Exact pruning: a sample k can only have w_k ≥ τ · max w when
|ξ_q − ξ_k|² ≤ (c_k² + max_d σ_qd²) (e* + 2 ln 1/τ), e* being any sample's exponent (the
nearest few give a tight one). Two ways find those samples:

- ball queries on KD trees, one per band of similar kernel widths (four bands per
  factor of two), each with the band's largest width: cheap where balls are small
  (few dimensions);
- one compiled pass over every sample: cheaper where balls hold many samples (many
  dimensions), since walking a tree there visits most of its nodes.

The search switches to the pass once ball queries return more than ``SCREEN_FRACTION``
of the samples. Either way the candidates' exponents are computed exactly and only
weights ≥ τ times the query's largest are summed, so both give the same sums.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tddp.plugins.models.lwr_kernels import pruned_sums
from tddp.plugins.models.lwr_numerics import paired_exponents

#: Width bands per factor of two in c.
BANDS_PER_OCTAVE = 4
#: A width band with fewer samples than this gets no tree; its samples are always weighed.
BAND_TREE_MIN = 64
#: When ball queries return more than this share of the samples, screen all samples.
SCREEN_FRACTION = 0.01


@dataclass
class Points:
    """The derived sample arrays a search reads (scaled coordinates, widths, outputs)."""

    xi: np.ndarray  # (M, D)
    xi_t: np.ndarray  # (D, M)
    width_sq: np.ndarray  # (M,)
    inverse_width_sq: np.ndarray  # (M,)
    outputs: np.ndarray  # ỹ (M, D_out), relative to the model's output reference
    width_range: np.ndarray  # (min c_k², max c_k²)
    rows: np.ndarray  # [ξ_k, ỹ_k, c_k²] (M, D + D_out + 1), see lwr_kernels.sample_rows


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
        self._ordered: tuple[Points, Points] | None = None  # (points, in tree order)

    def extend(self, old: int, count: int) -> bool:
        """Take samples old..count as loose ones; False when the trees should be rebuilt.

        Widths only shrink as samples arrive, so a band's largest width still bounds its
        members and the trees stay exact.
        """
        self.loose = np.concatenate([self.loose, np.arange(old, count)])
        return len(self.loose) <= max(4 * BAND_TREE_MIN, count // 16)

    def sums(
        self, points: Points, queries: np.ndarray, variance: np.ndarray, threshold: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sums W Φ (B, F) and W² Φ' (B, F') over the weights ≥ τ times each query's largest."""
        cut = 2.0 * math.log(1.0 / threshold)
        arrays = (points.xi, points.xi_t, points.width_sq, points.inverse_width_sq,
                  points.outputs, cut)  # fmt: skip
        if self.screen:
            ordered = self.in_tree_order(points)
            arrays = (ordered.xi, ordered.xi_t, ordered.width_sq, ordered.inverse_width_sq,
                      ordered.outputs, cut)  # fmt: skip
            return pruned_sums(queries, variance, *arrays, width_range=ordered.width_range,
                               rows=ordered.rows)  # fmt: skip
        batch = len(queries)
        near = min(4, self.built)
        _, nearest = self.tree.query(queries, k=near)
        best = paired_exponents(queries, variance, points.xi, points.width_sq,
                                np.repeat(np.arange(batch), near), nearest.reshape(-1))  # fmt: skip
        reach = best.reshape(batch, near).min(axis=1) + cut
        rows, cols = self._balls(queries, variance.max(axis=1), reach)
        self.screen = len(rows) > SCREEN_FRACTION * batch * len(points.xi)
        if self.screen:  # the next query screens: its kernel and order now, not inside it
            ordered = self.in_tree_order(points)
            pruned_sums(queries[:0], variance[:0], ordered.xi, ordered.xi_t, ordered.width_sq,
                        ordered.inverse_width_sq, ordered.outputs, cut,
                        width_range=ordered.width_range, rows=ordered.rows)  # fmt: skip
        # Pairs come sorted by query, then sample; every query has its nearest samples.
        indptr = np.zeros(batch + 1, dtype=np.intp)
        np.cumsum(np.bincount(rows, minlength=batch), out=indptr[1:])
        return pruned_sums(queries, variance, *arrays, candidates=(indptr, cols),
                           rows=points.rows)  # fmt: skip

    def in_tree_order(self, points: Points) -> Points:
        """``points`` with the samples in the KD tree's leaf order, later samples last.

        The sums do not depend on the order (up to rounding), but gathering the kept ones
        does: in leaf order a query's kept samples lie in far fewer runs of memory.
        """
        if self._ordered is None or self._ordered[0] is not points:
            order = np.concatenate([self.tree.indices, np.arange(self.built, len(points.xi))])
            xi = points.xi[order]
            self._ordered = (points, Points(
                xi, np.ascontiguousarray(xi.T), points.width_sq[order],
                points.inverse_width_sq[order], points.outputs[order], points.width_range,
                points.rows[order],
            ))  # fmt: skip
        return self._ordered[1]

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
