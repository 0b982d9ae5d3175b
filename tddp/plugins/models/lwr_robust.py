"""Robust local fitting for the ``lwr`` model (``robust: bisquare``): per-sample weights.

Each stored sample k gets a robustness weight r_k ∈ [r_floor, 1] that multiplies its
kernel weight in every fit (with and without the expectation improvement):

- e_k, the leave-one-out residual of sample k: its output minus the fit at x_k from the
  other samples (kernel weights × r, no query variance);
- s_o = 1.4826 · median_k |e_ko|, a robust scale per output (MAD about 0), floored;
- u_k = max_o |e_ko| / (t · s_o) with the tuning constant t (4.685 by default);
- r_k = (1 − u_k²)² for u_k < 1, else 0 (Tukey's bisquare), floored at ``R_FLOOR``.

Starting from r = 1 these steps are repeated ``iterations`` times. The weights are a
function of the samples alone, never of a query, so the Jacobian β of the fit is that of
a weighted regression with fixed per-sample weights.

**Schedule.** Recomputing all M weights costs M leave-one-out fits of O(M) each, so it
is done only at refit counts R_0 = ``start``, R_{i+1} = max(R_i + 1, ⌈g R_i⌉) (``g`` the
growth). Between refits a new sample j is judged against the model of the first R
samples (their weights r and scale s fixed): e_j is its residual against that fit and r_j
follows from e_j and s. A refit at R reads only the first R samples, with that subset's
own input scale and kernel widths; so the weights after M samples are a function of the
samples in arrival order, whether they came one at a time or all at once.

**Outlier risk.** The down-weighted mass stays in the output covariance: at a query with
kernel weights w_k (without r), P = Σ_k w_k (1 − r_k) e_k e_kᵀ / Σ_k w_k, which is
p · s̄² with p = Σ w (1 − r) / Σ w the local rate of down-weighted samples and
s̄² = Σ w (1 − r) e eᵀ / Σ w (1 − r) their mean squared size.

**Batches.** With robust fitting the kernel-weighted sums of a query are taken by one
compiled loop per query (``row_sums``), so a query gives the same bits alone or in a
batch; BLAS's products, used without it, differ in the last bits with the batch's size.
"""

from __future__ import annotations

import math

import numpy as np

from tddp.plugins.models.compiled import compiled
from tddp.plugins.models.lwr_fit import output_belief
from tddp.plugins.models.lwr_kernels import log_weights
from tddp.plugins.models.lwr_numerics import FeatureLayout, nearest_squared

#: MAD to standard deviation for normal residuals.
MAD_TO_SD = 1.4826
#: Smallest robustness weight: a query whose neighbours are all outliers still has mass.
R_FLOOR = 1e-6
#: Leave-one-out queries per chunk of a refit (fixed, so a refit is always the same sums).
LOO_CHUNK = 64


def bisquare(u: np.ndarray) -> np.ndarray:
    """Tukey's bisquare (1 − u²)² on u < 1, else 0, floored at ``R_FLOOR``."""
    inside = np.clip(1.0 - np.square(u), 0.0, None)
    return np.maximum(np.square(inside), R_FLOOR)


def refit_counts(start: int, growth: float, count: int) -> int:
    """The largest refit count R ≤ ``count`` (0 if ``count`` < ``start``)."""
    if count < start:
        return 0
    refit = start
    while True:
        following = max(refit + 1, math.ceil(growth * refit))
        if following > count:
            return refit
        refit = following


class SubsetFit:
    """The lwr fit over the first R samples, with that subset's own scale and widths."""

    def __init__(self, model, count: int):
        cfg = model.config
        x = model.store.inputs[:count]
        self.ref = model._output_ref
        centre, scale = model._scaling_from(x.min(axis=0), x.max(axis=0))
        self.centre, self.inverse_scale = centre, 1.0 / scale
        self.xi = (x - centre) * self.inverse_scale
        widths = np.clip(cfg.c_gain * np.sqrt(nearest_squared(self.xi)), cfg.c_min, cfg.c_max)
        self.width_sq = np.square(widths)
        self.inverse_width_sq = 1.0 / self.width_sq
        self.width_range = np.array([self.width_sq.min(), self.width_sq.max()])
        self.xi_t = np.ascontiguousarray(self.xi.T)
        self.layout: FeatureLayout = model._layout
        self.outputs = model.store.outputs[:count] - self.ref
        self.features = self.layout.features(self.xi, self.width_sq, self.outputs)
        self.ridge, self.error_dof = cfg.ridge, cfg.error_dof

    def fit(self, queries: np.ndarray, r: np.ndarray, exclude: np.ndarray | None):
        """Predictions ỹ (B, D_out) at scaled ``queries``; sample ``exclude[b]`` left out."""
        batch, dim = queries.shape
        logs = log_weights(queries, np.zeros_like(queries), self.xi_t, self.width_sq,
                           self.inverse_width_sq, self.width_range)  # fmt: skip
        if exclude is not None:
            logs[np.arange(batch), exclude] = -np.inf
        weights = np.exp(logs) * r
        sums = weights @ self.features
        # W² Φ' only enters Q's degrees of freedom; the prediction does not read it.
        sums_sq = np.zeros((batch, self.layout.size_squared))
        count = len(self.xi) - (exclude is not None)
        prediction, _, _ = output_belief(
            sums, sums_sq, self.layout, queries, np.zeros_like(queries),
            np.zeros((batch, dim, dim)), self.inverse_scale, self.ridge, count, self.error_dof,
        )  # fmt: skip
        return prediction


class RobustWeights:
    """r_k, the residuals e_k and the scale s of one model's samples (see module doc)."""

    def __init__(self, model):
        cfg = model.config
        self.tuning, self.iterations = cfg.robust_tuning, cfg.robust_iterations
        self.start, self.growth = cfg.robust_start, cfg.robust_growth
        self.floor = cfg.robust_scale_floor
        self.refit = 0  # R of the weights below
        self.count = 0
        self.weights = np.ones(0)
        self.residuals = np.zeros((0, model.output_dim))
        self.scale = np.ones(model.output_dim)
        self._subset: SubsetFit | None = None
        self.risk_rows: np.ndarray | None = None  # [1, 1 − r, (1 − r) upper(e eᵀ)] (M, ·)

    def update(self, model) -> None:
        """Bring the weights up to the model's stored samples."""
        count = model.store.count
        if count == self.count:
            return
        refit = refit_counts(self.start, self.growth, count)
        if refit != self.refit or count < self.count:
            self._refit(model, refit)
        if refit == 0:  # too few samples to judge any: all count fully
            self.weights = np.ones(count)
            self.residuals = np.zeros((count, model.output_dim))
        else:
            subset, r = self._subset, self.weights[:refit]
            weights, residuals = [self.weights], [self.residuals]
            inputs, outputs = model.store.inputs, model.store.outputs
            for j in range(self.count, count):  # one at a time: the same sums however they came
                query = ((inputs[j] - subset.centre) * subset.inverse_scale)[None, :]
                error = (outputs[j] - subset.ref - subset.fit(query, r, None)[0])[None, :]
                residuals.append(error)
                weights.append(self._weights(error))
            self.weights = np.concatenate(weights)
            self.residuals = np.concatenate(residuals)
        self.count = count
        self.risk_rows = risk_rows(self.weights, self.residuals, model._layout)

    def _refit(self, model, refit: int) -> None:
        self.refit = refit
        self._subset = None
        if refit == 0:
            return
        subset = SubsetFit(model, refit)
        r = np.ones(refit)
        residuals = np.zeros_like(subset.outputs)
        for _ in range(self.iterations):
            for start in range(0, refit, LOO_CHUNK):
                rows = np.arange(start, min(refit, start + LOO_CHUNK))
                fit = subset.fit(subset.xi[rows], r, rows)
                residuals[rows] = subset.outputs[rows] - fit
            self.scale = robust_scale(residuals, subset.outputs, self.floor)
            r = self._weights(residuals)
        self._subset = subset
        self.weights, self.residuals, self.count = r, residuals, refit

    def _weights(self, residuals: np.ndarray) -> np.ndarray:
        u = np.max(np.abs(residuals) / self.scale, axis=1) / self.tuning
        return bisquare(u)


def robust_scale(residuals: np.ndarray, outputs: np.ndarray, fraction: float) -> np.ndarray:
    """s_o = 1.4826 · median |e_o|, floored at ``fraction`` times the outputs' standard
    deviation (and at 1e-12 times their largest magnitude, or 1e-12)."""
    scale = MAD_TO_SD * np.median(np.abs(residuals), axis=0)
    floor = np.maximum(
        fraction * outputs.std(axis=0), 1e-12 * np.maximum(np.abs(outputs).max(axis=0), 1.0)
    )
    return np.maximum(scale, floor)


def risk_rows(weights: np.ndarray, residuals: np.ndarray, layout: FeatureLayout) -> np.ndarray:
    """Per-sample rows [1, 1 − r, (1 − r) upper(e eᵀ)] whose kernel-weighted sums give P."""
    out = layout.output_dim
    upper = np.triu_indices(out)
    outer = (residuals[:, :, None] * residuals[:, None, :])[:, upper[0], upper[1]]
    rejected = 1.0 - weights
    return np.concatenate([np.ones((len(weights), 1)), rejected[:, None],
                           rejected[:, None] * outer], axis=1)  # fmt: skip


def risk_from_sums(sums: np.ndarray, output_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(p (B,), P (B, D_out, D_out)) from the kernel-weighted sums of ``risk_rows``."""
    total = sums[:, 0]
    rate = sums[:, 1] / total
    upper = np.triu_indices(output_dim)
    risk = np.zeros((len(sums), output_dim, output_dim))
    values = sums[:, 2:] / total[:, None]
    risk[:, upper[0], upper[1]] = values
    risk[:, upper[1], upper[0]] = values
    return rate, risk


def row_sums(weights: np.ndarray, features: np.ndarray) -> np.ndarray:
    """weights (B, M) @ features (M, F), each row summed in sample order by one compiled
    loop: a query's sums are the same bits alone or in any batch (BLAS's are not)."""
    out = np.empty((len(weights), features.shape[1]))
    _row_sums(np.ascontiguousarray(weights), np.ascontiguousarray(features), out)
    return out


@compiled
def _row_sums(weights, features, out):
    batch, count = weights.shape
    width = features.shape[1]
    for b in range(batch):
        row = out[b]
        row[:] = 0.0
        for k in range(count):
            w = weights[b, k]
            if w != 0.0:
                sample = features[k]
                for f in range(width):
                    row[f] += w * sample[f]
