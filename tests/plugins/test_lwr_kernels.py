"""The ``lwr`` model's compiled kernels against direct numpy formulas (Eq. 15–19)."""

from __future__ import annotations

import numpy as np
import pytest

from tddp.plugins.models import lwr_kernels
from tddp.plugins.models.lwr_fit import JITTER, _cholesky_inverse, output_belief
from tddp.plugins.models.lwr_kernels import kernel_exponents, pruned_sums
from tddp.plugins.models.lwr_numerics import FeatureLayout


def formula_exponents(q, var, points, width_sq):
    diff = q[:, None, :] - points[None, :, :]
    return (np.square(diff) / (width_sq[None, :, None] + var[:, None, :])).sum(axis=2)


def samples(rng, count, dim, out_dim):
    xi = rng.uniform(-1, 1, (count, dim))
    y = np.c_[np.sin(2 * xi @ rng.normal(size=(dim, out_dim)))] + 0.05 * rng.normal(
        size=(count, out_dim)
    )
    width_sq = rng.uniform(0.05, 0.5, count) ** 2
    return xi, y, width_sq


@pytest.mark.parametrize("dim", [1, 2, 7])
def test_kernel_exponents_match_the_formula(dim):
    rng = np.random.default_rng(dim)
    points = rng.uniform(-2, 2, (300, dim))
    width_sq = rng.uniform(1e-3, 1.0, 300)
    q = rng.uniform(-2, 2, (6, dim))
    var = rng.uniform(0, 0.3, (6, dim))
    var[0] = 0.0  # no variance: the division-free branch
    var[1, 0] = 0.0  # one dimension without variance
    var[2] = 0.01  # one variance for all: one group
    var[3, : (dim + 1) // 2] = 0.02  # some dimensions share a variance
    got = kernel_exponents(q, var, np.ascontiguousarray(points.T), width_sq, 1.0 / width_sq)
    np.testing.assert_allclose(got, formula_exponents(q, var, points, width_sq), rtol=1e-13)


@pytest.mark.parametrize("scale", [1e-30, 1e40])
def test_kernel_exponents_divide_in_pairs_where_one_product_would_leave_the_range(scale):
    # 7 groups of variances near 1e40 (or 1e-30): their product is beyond 1e±200.
    rng = np.random.default_rng(3)
    points = rng.uniform(-1, 1, (700, 7)) * np.sqrt(scale)  # more than one block of samples
    width_sq = rng.uniform(0.5, 1.0, 700) * scale
    q, var = rng.uniform(-1, 1, (3, 7)) * np.sqrt(scale), rng.uniform(0, 1, (3, 7)) * scale
    assert 7 * abs(np.log10(scale)) > lwr_kernels.PRODUCT_LIMIT
    got = kernel_exponents(q, var, np.ascontiguousarray(points.T), width_sq, 1.0 / width_sq)
    np.testing.assert_allclose(got, formula_exponents(q, var, points, width_sq), rtol=1e-13)


def test_log_weights_are_the_shifted_halved_exponents():
    rng = np.random.default_rng(4)
    points = rng.uniform(-1, 1, (600, 5))
    width_sq = rng.uniform(0.01, 0.2, 600)
    q, var = rng.uniform(-1, 1, (4, 5)), rng.uniform(0, 0.01, (4, 5))
    var[0] = 0.0
    e = formula_exponents(q, var, points, width_sq)
    got = lwr_kernels.log_weights(q, var, np.ascontiguousarray(points.T), width_sq, 1 / width_sq)
    np.testing.assert_allclose(got, -0.5 * (e - e.min(axis=1, keepdims=True)), atol=1e-12)
    assert (got.max(axis=1) == 0.0).all()


def test_kernel_exponents_divide_one_by_one_where_pairs_would_overflow():
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (50, 4)) * 1e95
    width_sq = np.full(50, 1e190)
    assert width_sq.max() > lwr_kernels.PAIRING_LIMIT
    q, var = rng.uniform(-1, 1, (3, 4)) * 1e95, np.full((3, 4), 1e189)
    got = kernel_exponents(q, var, np.ascontiguousarray(points.T), width_sq, 1.0 / width_sq)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, formula_exponents(q, var, points, width_sq), rtol=1e-13)


def dense_sums(q, var, xi, y, width_sq, cut=np.inf):
    e = formula_exponents(q, var, xi, width_sq)
    excess = e - e.min(axis=1, keepdims=True)
    w = np.where(excess <= cut, np.exp(-0.5 * excess), 0.0)
    layout = FeatureLayout(xi.shape[1], y.shape[1])
    return w @ layout.features(xi, width_sq, y), np.square(w) @ layout.features_squared(xi)


@pytest.mark.parametrize("cut", [np.inf, 3.0])
def test_pruned_sums_equal_the_feature_sums_of_the_kept_samples(cut):
    rng = np.random.default_rng(2)
    count = 3 * lwr_kernels.GATHER_BLOCK + 17  # several blocks of gathered samples
    xi, y, width_sq = samples(rng, count, 3, 2)
    q, var = rng.uniform(-1, 1, (5, 3)), rng.uniform(0, 0.05, (5, 3))
    var[1] = 0.0
    expected = dense_sums(q, var, xi, y, width_sq, cut)
    every = pruned_sums(q, var, xi, np.ascontiguousarray(xi.T), width_sq, 1 / width_sq, y, cut)
    # A search's candidates: a superset of the kept samples, in increasing order.
    mask = rng.uniform(size=(5, count)) < 0.5
    mask |= formula_exponents(q, var, xi, width_sq) <= 1e9  # all of them pass the bound
    rows, cols = np.nonzero(mask)
    indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=5))]
    listed = pruned_sums(q, var, xi, np.ascontiguousarray(xi.T), width_sq, 1 / width_sq, y,
                         cut, candidates=(indptr, cols))  # fmt: skip
    for got in (every, listed):
        np.testing.assert_allclose(got[0], expected[0], rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(got[1], expected[1], rtol=1e-11, atol=1e-12)
    if np.isfinite(cut):  # the cut really dropped samples
        assert not np.allclose(expected[0], dense_sums(q, var, xi, y, width_sq)[0])


def direct_belief(xi, y, width_sq, w, q, var, cov, inverse_scale, ridge, error_dof):
    """Eq. 15–19 from the samples themselves: weighted ridge least squares about the mean."""
    total = w.sum()
    mean, y_mean = w @ xi / total, w @ y / total
    penalty = ridge * total * (w @ width_sq / total + var)
    x = xi - mean
    system = x.T @ (w[:, None] * x) + np.diag(penalty)
    beta = np.linalg.solve(system, x.T @ (w[:, None] * (y - y_mean)))
    prediction = y_mean + (q - mean) @ beta
    residual = y - y_mean - x @ beta
    scatter = residual.T @ (w[:, None] * residual)
    if error_dof == "paper":
        dof = total * (1 - (len(mean) + 1) / len(xi))
    else:
        inverse = np.linalg.inv(system)
        kernel = inverse + inverse @ np.diag(penalty) @ inverse
        second = x.T @ (np.square(w)[:, None] * x)
        dof = total - np.square(w).sum() / total - np.trace(kernel @ second)
    q_cov = scatter / dof + np.eye(y.shape[1]) * JITTER * (w @ np.square(y)).sum() / dof
    jacobian = beta.T * inverse_scale
    return prediction, q_cov + jacobian @ cov @ jacobian.T, jacobian


@pytest.mark.parametrize("error_dof", ["effective", "paper"])
def test_output_belief_equals_direct_weighted_least_squares(error_dof):
    rng = np.random.default_rng(3)
    dim, out_dim = 4, 3
    xi, y, width_sq = samples(rng, 200, dim, out_dim)
    q, var = rng.uniform(-0.8, 0.8, (4, dim)), rng.uniform(0, 0.05, (4, dim))
    root = rng.normal(size=(4, dim, dim)) * 0.1
    cov = root @ np.swapaxes(root, 1, 2)
    inverse_scale = rng.uniform(0.5, 2.0, dim)
    sums, sums_sq = dense_sums(q, var, xi, y, width_sq)
    layout = FeatureLayout(dim, out_dim)
    got = output_belief(sums, sums_sq, layout, q, var, cov, inverse_scale, 1e-3, 200, error_dof)
    e = formula_exponents(q, var, xi, width_sq)
    for b in range(4):
        w = np.exp(-0.5 * (e[b] - e[b].min()))
        expected = direct_belief(xi, y, width_sq, w, q[b], var[b], cov[b], inverse_scale,
                                 1e-3, error_dof)  # fmt: skip
        for g, x in zip(got, expected, strict=True):
            np.testing.assert_allclose(g[b], x, rtol=1e-8, atol=1e-10)


def test_cholesky_inverse_and_its_refusal_of_singular_systems():
    rng = np.random.default_rng(4)
    root = rng.normal(size=(6, 6))
    spd = root @ root.T + 0.1 * np.eye(6)
    inverse = np.empty((6, 6))
    assert _cholesky_inverse(spd, inverse)
    np.testing.assert_allclose(inverse, np.linalg.inv(spd), rtol=1e-10)
    assert not _cholesky_inverse(np.ones((3, 3)), np.empty((3, 3)))


def test_singular_local_system_is_pseudo_inverted_not_raised():
    # Two identical input columns and a vanishing ridge: the system is singular.
    rng = np.random.default_rng(5)
    t = rng.uniform(-1, 1, 100)
    xi, y = np.c_[t, t], (3 * t + 1)[:, None]
    width_sq = np.full(100, 0.25)
    q, var = np.array([[0.3, 0.3]]), np.zeros((1, 2))
    sums, sums_sq = dense_sums(q, var, xi, y, width_sq)
    mean, cov, jacobian = output_belief(sums, sums_sq, FeatureLayout(2, 1), q, var,
                                        np.zeros((1, 2, 2)), np.ones(2), 1e-300, 100,
                                        "effective")  # fmt: skip
    assert np.isfinite(mean).all() and np.isfinite(cov).all() and np.isfinite(jacobian).all()
    np.testing.assert_allclose(mean, [[1.9]], atol=1e-8)  # exact along the data's line
    np.testing.assert_allclose(jacobian.sum(), 3.0, atol=1e-8)


def test_smallest_equals_numpy_min_for_every_length_and_position():
    rng = np.random.default_rng(5)
    for count in range(1, 12):
        for position in range(count):
            values = rng.uniform(1, 2, count)
            values[position] = 0.5
            assert lwr_kernels._smallest(values) == values.min() == 0.5
    values = rng.normal(size=100003)
    assert lwr_kernels._smallest(values) == values.min()
