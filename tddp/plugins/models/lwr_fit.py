"""The ``lwr`` model's local fit (Eq. 15–17) and output belief (Eq. 18, 19), compiled.

The fit at a query works on the weighted sums of the sample features (see
``FeatureLayout``) and on matrices of D_in ≤ a
few dozen rows: numpy would spend most of its time on call overhead (about fifty small
operations per query), so one compiled loop over the queries does the arithmetic instead.

The fit is centred on the weighted mean of the inputs, where the bias decouples: it is
the weighted mean output and is not regularised. The ridge acts on the slopes in units
of the kernel's mean width h (per dimension), so λ is dimensionless. The system is
Jacobi-scaled and inverted by Cholesky, which keeps the inverse accurate whatever the
units; a system that is not numerically positive definite is pseudo-inverted instead,
so no query ever raises.
"""

from __future__ import annotations

import numpy as np

from tddp.plugins.models.compiled import compiled
from tddp.plugins.models.lwr_numerics import FeatureLayout

#: Relative size of the rounding in the weighted sums, added to Q's diagonal.
JITTER = 64.0 * np.finfo(float).eps


def output_belief(
    sums: np.ndarray,
    sums_sq: np.ndarray,
    layout: FeatureLayout,
    queries: np.ndarray,
    query_var: np.ndarray,
    cov: np.ndarray,
    inverse_scale: np.ndarray,
    ridge: float,
    count: int,
    error_dof: str,
):
    """Output beliefs at B queries from the weighted sums of their samples' features.

    ``sums`` = W Φ (B, size) and ``sums_sq`` = W² Φ' (B, size_squared), with the weights
    scaled so that each query's largest is 1; ``queries`` ξ (B, D) and ``query_var``
    (B, D) in scaled units (zero without the expectation improvement); ``cov`` Σ (B, D, D)
    in input units; ``inverse_scale`` dξ/dx (D,); ``count`` M.

    Returns the prediction ỹ (B, D_out) (relative to the model's output reference), the
    covariance J Σ Jᵀ + Q (B, D_out, D_out) (Eq. 19, Q from Eq. 17) and the Jacobian
    J = β dξ/dx (B, D_out, D).
    """
    batch, dim, out_dim = len(queries), layout.input_dim, layout.output_dim
    prediction = np.empty((batch, out_dim))
    covariance = np.empty((batch, out_dim, out_dim))
    jacobian = np.empty((batch, out_dim, dim))
    _output_belief(
        np.ascontiguousarray(sums, dtype=np.float64),
        np.ascontiguousarray(sums_sq, dtype=np.float64),
        layout.scatter,
        layout.scatter_in,
        layout.width,
        layout.out_diag_columns,
        np.ascontiguousarray(queries, dtype=np.float64),
        np.ascontiguousarray(query_var, dtype=np.float64),
        np.ascontiguousarray(cov, dtype=np.float64),
        np.ascontiguousarray(inverse_scale, dtype=np.float64),
        float(ridge),
        int(count),
        error_dof == "paper",
        prediction,
        covariance,
        jacobian,
    )
    return prediction, covariance, jacobian


@compiled
def _cholesky_inverse(system, inverse):
    """inverse ← system⁻¹ for SPD ``system`` (D, D); False if a pivot is not positive."""
    dim = system.shape[0]
    lower = np.zeros((dim, dim))
    for j in range(dim):
        pivot = system[j, j]
        for m in range(j):
            pivot -= lower[j, m] * lower[j, m]
        if not pivot > 0.0 or not np.isfinite(pivot):
            return False
        root = np.sqrt(pivot)
        lower[j, j] = root
        for i in range(j + 1, dim):
            value = system[i, j]
            for m in range(j):
                value -= lower[i, m] * lower[j, m]
            lower[i, j] = value / root
    # L⁻¹ by forward substitution, then A⁻¹ = L⁻ᵀ L⁻¹.
    inv_lower = np.zeros((dim, dim))
    for j in range(dim):
        inv_lower[j, j] = 1.0 / lower[j, j]
        for i in range(j + 1, dim):
            value = 0.0
            for m in range(j, i):
                value -= lower[i, m] * inv_lower[m, j]
            inv_lower[i, j] = value / lower[i, i]
    for i in range(dim):
        for j in range(i + 1):
            value = 0.0
            for m in range(i, dim):
                value += inv_lower[m, i] * inv_lower[m, j]
            inverse[i, j] = value
            inverse[j, i] = value
    return True


@compiled
def _output_belief(
    all_sums, all_sums_sq, scatter_index, scatter_in_index, width_column, out_diag_columns,
    queries, query_var, cov, inverse_scale, ridge, count, paper_dof,
    prediction, covariance, jacobian,
):  # fmt: skip
    """Per query: moments, regularised inverse, slopes, Q's degrees of freedom, Q, J Σ Jᵀ."""
    batch, dim = queries.shape
    out_dim = prediction.shape[1]
    joint = dim + out_dim
    mean = np.empty(joint)
    scatter = np.empty((joint, joint))
    penalty = np.empty(dim)
    scale = np.empty(dim)
    system = np.empty((dim, dim))
    inverse = np.empty((dim, dim))
    slopes = np.empty((dim, out_dim))
    kernel = np.empty((dim, dim))
    spread = np.empty((dim, out_dim))
    for b in range(batch):
        sums = all_sums[b]
        sums_sq = all_sums_sq[b]
        s0 = sums[0]
        _moments(sums, scatter_index, mean, scatter)
        mean_width_sq = sums[width_column] * (1.0 / s0)  # Σ w c² / Σ w
        for i in range(dim):
            penalty[i] = ridge * s0 * (mean_width_sq + query_var[b, i])  # λ Σw h²
        _regularised_inverse(scatter, penalty, scale, system, inverse)
        _slopes(inverse, scatter, mean, queries[b], slopes, prediction[b])
        dof = _error_dof(
            sums, sums_sq, scatter_in_index, mean, inverse, penalty, kernel, count, paper_dof
        )
        _error_covariance(sums, out_diag_columns, scatter, slopes, penalty, dof, covariance[b])
        _input_spread(slopes, inverse_scale, cov[b], spread, jacobian[b], covariance[b])


@compiled
def _moments(sums, scatter_index, mean, scatter):
    """The weighted mean of z = [ξ, ỹ] and its weighted scatter about it, [[G, C], [Cᵀ, C_yy]]."""
    joint = len(mean)
    inv_s0 = 1.0 / sums[0]
    for i in range(joint):
        mean[i] = sums[1 + i] * inv_s0
    for i in range(joint):
        for j in range(joint):
            scatter[i, j] = sums[scatter_index[i, j]] - sums[1 + i] * mean[j]


@compiled
def _regularised_inverse(scatter, penalty, scale, system, inverse):
    """inverse ← A⁻¹, A = G + Λ: Jacobi-scaled, by Cholesky, pseudo-inverted if not SPD."""
    dim = len(penalty)
    for i in range(dim):
        scale[i] = 1.0 / np.sqrt(scatter[i, i] + penalty[i])
    for i in range(dim):
        for j in range(dim):
            system[i, j] = scatter[i, j] * scale[i] * scale[j]
        system[i, i] = (scatter[i, i] + penalty[i]) * scale[i] * scale[i]
    if not _cholesky_inverse(system, inverse):
        inverse[:, :] = np.linalg.pinv(system)
    for i in range(dim):
        for j in range(dim):
            inverse[i, j] *= scale[i] * scale[j]


@compiled
def _slopes(inverse, scatter, mean, query, slopes, prediction):
    """β = A⁻¹ C (Eq. 15) into ``slopes`` and the prediction at the query (Eq. 16, 18)."""
    dim, out_dim = slopes.shape
    for i in range(dim):
        for o in range(out_dim):
            value = 0.0
            for m in range(dim):
                value += inverse[i, m] * scatter[m, dim + o]
            slopes[i, o] = value
    for o in range(out_dim):
        value = mean[dim + o]
        for i in range(dim):
            value += (query[i] - mean[i]) * slopes[i, o]
        prediction[o] = value


@compiled
def _error_dof(sums, sums_sq, scatter_in_index, mean, inverse, penalty, kernel, count, paper_dof):
    """Degrees of freedom of Q (Eq. 17), floored at 1e-4 Σw."""
    dim = len(penalty)
    s0 = sums[0]
    floor = 1e-4 * s0
    if paper_dof:
        params = dim + 1
        dof = s0 * (1.0 - params / count) if count > params else floor
    else:
        # E[Σ w r rᵀ] = σ² (tr W − 2 tr(W H) + tr(Hᵀ W H)): Eq. 17's tr(W)(1 − D/M)
        # with D/M replaced by its weighted counterpart (equal to it when W = I,
        # λ = 0). With A = G + Λ and G'' = Σ w² v vᵀ: dof = Σw − Σw²/Σw − tr(K G''),
        # K = A⁻¹ + A⁻¹ Λ A⁻¹, G'' expanded about the weighted mean m.
        t0 = sums_sq[0]
        for i in range(dim):
            for j in range(dim):
                value = inverse[i, j]
                for m in range(dim):
                    value += inverse[i, m] * penalty[m] * inverse[m, j]
                kernel[i, j] = value
        trace = 0.0
        for i in range(dim):
            k_mean = 0.0
            k_first = 0.0
            for j in range(dim):
                trace += kernel[i, j] * sums_sq[scatter_in_index[i, j]]
                k_mean += kernel[i, j] * mean[j]
                k_first += kernel[i, j] * sums_sq[1 + j]
            trace += mean[i] * (t0 * k_mean - 2.0 * k_first)
        dof = s0 - t0 * (1.0 / s0) - trace
    return max(dof, floor)


@compiled
def _error_covariance(sums, out_diag_columns, scatter, slopes, penalty, dof, covariance):
    """Q (Eq. 17) into ``covariance`` (D_out, D_out), symmetrised.

    The weighted residual scatter Σ w (ỹ − ŷ)(ỹ − ŷ)ᵀ = C_yy − Cᵀ A⁻¹ C − βᵀ Λ β; the
    rounding in the sums is of order eps·Σ w ỹ², a jitter of that size keeps Q PSD.
    """
    dim, out_dim = slopes.shape
    total = 0.0
    for o in range(out_dim):
        total += sums[out_diag_columns[o]]
    for o in range(out_dim):
        for p in range(o + 1):
            value = scatter[dim + o, dim + p]
            for i in range(dim):
                value -= slopes[i, o] * (scatter[i, dim + p] + penalty[i] * slopes[i, p])
            other = scatter[dim + p, dim + o]
            for i in range(dim):
                other -= slopes[i, p] * (scatter[i, dim + o] + penalty[i] * slopes[i, o])
            value = 0.5 * (value + other) / dof
            covariance[o, p] = value
            covariance[p, o] = value
        covariance[o, o] += JITTER * total / dof


@compiled
def _input_spread(slopes, inverse_scale, cov, spread, jacobian, covariance):
    """J = β dξ/dx into ``jacobian``, and Eq. 19's J Σ Jᵀ added to ``covariance``."""
    dim, out_dim = slopes.shape
    for o in range(out_dim):
        for i in range(dim):
            jacobian[o, i] = slopes[i, o] * inverse_scale[i]
    for i in range(dim):
        for o in range(out_dim):
            value = 0.0
            for j in range(dim):
                value += cov[i, j] * jacobian[o, j]
            spread[i, o] = value  # Σ Jᵀ
    for o in range(out_dim):
        for p in range(o + 1):
            value = 0.0
            for i in range(dim):
                value += jacobian[o, i] * spread[i, p] + jacobian[p, i] * spread[i, o]
            covariance[o, p] += 0.5 * value
            if p != o:
                covariance[p, o] += 0.5 * value
