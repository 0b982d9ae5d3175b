"""``check_model``: the model protocol, with Jacobians against central differences.

``check_model(model, inputs)`` exercises any object that follows the model protocol
(``tddp.Model``): shapes, finite outputs, symmetric positive semi-definite covariances,
batch consistency, and — where the model says its Jacobian is exact
(``exact_jacobian = True``) — Jacobians against central differences.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class ModelReport:
    """What [`check_model`][tddp.testing.check_model] measured; every check it names passed."""

    batch: int
    input_dim: int
    output_dim: int
    checks: list[str] = field(default_factory=list)
    max_asymmetry: float = 0.0  # relative to the covariance's largest entry
    min_eigenvalue: float = 0.0  # relative to the covariance's largest eigenvalue
    jacobian_error: float | None = None  # relative, vs central differences
    jacobian_compared: bool = False


def _fail(what: str) -> None:
    raise AssertionError(f"check_model: {what}")


def _default_cov(inputs: np.ndarray) -> np.ndarray:
    """A small, full-rank input covariance: 5% of each dimension's spread, correlated."""
    spread = inputs.std(axis=0) if len(inputs) > 1 else np.abs(inputs[0])
    spread = np.where(spread > 0, spread, 1.0) * 0.05
    dim = inputs.shape[1]
    corr = 0.5 * np.eye(dim) + 0.5 * np.full((dim, dim), 0.3)
    corr[np.arange(dim), np.arange(dim)] = 1.0
    return np.broadcast_to(corr * np.outer(spread, spread), (len(inputs), dim, dim)).copy()


def check_model(
    model: Any,
    inputs: np.ndarray,
    cov: np.ndarray | None = None,
    *,
    step: float = 1e-6,
    jacobian_rtol: float = 1e-4,
    psd_tol: float = 1e-9,
    batch_rtol: float = 1e-7,
) -> ModelReport:
    """Check ``model`` at the input means ``inputs``; raise AssertionError on a failure.

    Predictions are made with zero input covariance and with ``cov``. Learned models
    must be ``ready``. Jacobians are compared with central differences only when
    ``type(model).exact_jacobian`` is true.

    Args:
        model: an object following the model protocol ([`Model`][tddp.Model]).
        inputs: input means (B, D_in).
        cov: input covariances (B, D_in, D_in); default a small correlated one.
        step: relative step of the central differences.
        jacobian_rtol: largest relative Jacobian error accepted.
        psd_tol: most negative relative eigenvalue of a covariance accepted.
        batch_rtol: largest relative difference between a batch and its rows one by one.

    Returns:
        A [`ModelReport`][tddp.testing.ModelReport] of what was measured.
    """
    x = np.array(inputs, dtype=float)
    name = getattr(model, "plugin_name", type(model).__name__)
    covs = _input_covariances(model, name, x, cov)
    batch, dim = x.shape
    report = ModelReport(batch=batch, input_dim=dim, output_dim=-1)
    results = [
        _checked_prediction(model, name, x, c, label, psd_tol, report)
        for label, c in zip(("zero input covariance", "given input covariance"), covs, strict=True)
    ]
    report.checks += ["shapes", "finite", "symmetric", "positive semi-definite"]
    _check_repeatable(model, name, x, covs[1], results[1], batch_rtol, report)
    if getattr(type(model), "exact_jacobian", False):
        _check_jacobians(model, name, x, covs, results, step, jacobian_rtol, report)
    return report


def _input_covariances(model, name: str, x: np.ndarray, cov) -> list[np.ndarray]:
    """The two input covariances predicted with: zero, and the given (or a default) one;
    fails on inputs that are not a finite (B, D_in) array and on a model not ready."""
    if x.ndim != 2 or len(x) == 0:
        _fail(f"inputs must be a non-empty (B, D_in) array, got shape {x.shape}")
    if not np.isfinite(x).all():
        _fail("inputs must be finite")
    batch, dim = x.shape
    if getattr(model, "learned", False) and not getattr(model, "ready", True):
        _fail(f"{name} is a learned model that is not ready; give it samples first")
    given = _default_cov(x) if cov is None else np.array(cov, dtype=float)
    if given.shape != (batch, dim, dim):
        _fail(f"cov must be ({batch}, {dim}, {dim}), got {given.shape}")
    return [np.zeros((batch, dim, dim)), given]


def _checked_prediction(model, name, x, c, label, psd_tol, report):
    """One prediction, its arguments left alone, of the right shapes, finite and with a
    symmetric PSD covariance; sets ``report.output_dim``."""
    batch, dim = x.shape
    x_before, c_before = x.copy(), c.copy()
    result = _predict(model, name, x, c, label)
    if not (np.array_equal(x, x_before) and np.array_equal(c, c_before)):
        _fail(f"{name}.predict modified its arguments ({label})")
    mean, out_cov, jac = result
    out = mean.shape[1] if mean.ndim == 2 else -1
    if mean.shape != (batch, out) or out < 1:
        _fail(f"{name}: mean must be ({batch}, D_out), got {mean.shape} ({label})")
    if report.output_dim not in (-1, out):
        _fail(f"{name}: D_out changed between calls ({report.output_dim} then {out})")
    report.output_dim = out
    if out_cov.shape != (batch, out, out):
        _fail(f"{name}: cov must be ({batch}, {out}, {out}), got {out_cov.shape} ({label})")
    if jac.shape != (batch, out, dim):
        _fail(f"{name}: jacobian must be ({batch}, {out}, {dim}), got {jac.shape} ({label})")
    for what, array in (("mean", mean), ("cov", out_cov), ("jacobian", jac)):
        if not np.isfinite(array).all():
            rows = np.unique(np.argwhere(~np.isfinite(array))[:, 0])
            _fail(f"{name}: non-finite {what} at batch rows {rows[:5].tolist()} ({label})")
    _check_psd(name, out_cov, psd_tol, label, report)
    return result


def _check_repeatable(model, name, x, c, result, batch_rtol, report) -> None:
    """The same prediction again, and for the first and last rows alone."""
    again = _predict(model, name, x, c, "repeated call")
    for a, b, what in zip(again, result, ("mean", "cov", "jacobian"), strict=True):
        if not np.allclose(a, b, rtol=batch_rtol, atol=0.0):
            _fail(f"{name}: a repeated call gave a different {what}")
    report.checks.append("deterministic")
    for row in sorted({0, len(x) - 1}):
        single = _predict(model, name, x[row : row + 1], c[row : row + 1], "one row")
        for a, b, what in zip(single, result, ("mean", "cov", "jacobian"), strict=True):
            scale = np.abs(b[row]).max() + 1e-300
            if np.abs(a[0] - b[row]).max() > batch_rtol * scale + 1e-12:
                _fail(f"{name}: row {row} predicted alone differs from the batch ({what})")
    report.checks.append("batch-consistent")


def _check_jacobians(model, name, x, covs, results, step, jacobian_rtol, report) -> None:
    """The Jacobians of both predictions against central differences."""
    for label, c, result in zip(("zero", "given"), covs, results, strict=True):
        error = _jacobian_error(model, name, x, c, result[2], step)
        report.jacobian_error = max(report.jacobian_error or 0.0, error)
        if error > jacobian_rtol:
            _fail(
                f"{name}: the Jacobian differs from central differences by {error:.3g} "
                f"(relative; tolerance {jacobian_rtol:g}) with {label} input covariance"
            )
    report.jacobian_compared = True
    report.checks.append("jacobian vs central differences")


def _predict(model, name, x, c, label):
    try:
        result = model.predict(x.copy(), c.copy())
    except Exception as error:
        raise AssertionError(
            f"check_model: {name}.predict raised {type(error).__name__}: {error} ({label})"
        ) from error
    if not isinstance(result, tuple | list) or len(result) != 3:
        _fail(f"{name}.predict must return (mean, cov, jacobian), got {type(result).__name__}")
    return tuple(np.asarray(r, dtype=float) for r in result)


def _check_psd(name, cov, tol, label, report):
    scale = np.abs(cov).max(axis=(1, 2))
    scale = np.where(scale > 0, scale, 1.0)
    asym = (np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2)) / scale).max()
    report.max_asymmetry = max(report.max_asymmetry, float(asym))
    if asym > tol:
        _fail(f"{name}: output covariance not symmetric (relative asymmetry {asym:.3g}; {label})")
    eig = np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, 1, 2)))
    top = np.maximum(eig[:, -1], 1e-300)
    low = (eig[:, 0] / top).min()
    report.min_eigenvalue = min(report.min_eigenvalue, float(low))
    if low < -tol:
        row = int(np.argmin(eig[:, 0] / top))
        _fail(
            f"{name}: output covariance not positive semi-definite at batch row {row} "
            f"(smallest eigenvalue {eig[row, 0]:.3g}, largest {eig[row, -1]:.3g}; {label})"
        )


def _jacobian_error(model, name, x, c, jac, step):
    batch, dim = x.shape
    h = step * (1.0 + np.abs(x))  # (B, D)
    numeric = np.empty_like(jac)
    for d in range(dim):  # one batched call per input dimension and side
        plus, minus = x.copy(), x.copy()
        plus[:, d] += h[:, d]
        minus[:, d] -= h[:, d]
        up = _predict(model, name, plus, c, "central difference")[0]
        down = _predict(model, name, minus, c, "central difference")[0]
        numeric[:, :, d] = (up - down) / (2.0 * h[:, d, None])
    scale = np.maximum(np.abs(numeric).max(), 1.0)
    return float(np.abs(numeric - jac).max() / scale)
