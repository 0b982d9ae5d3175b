"""The authors' LWR prediction, re-implemented as a benchmark baseline for ``bench/lwr.py``.

It follows the approach of the authors' ``TLWR.Predict`` (Sec. III of the paper), step
by step, in the same order and with the same array sizes:

1. the weight of every sample in a Python loop over the samples, each a small numpy
   expression exp(−½ Σ_d Δ_d² / (c_k² + σ_d²)) (the expectation improvement);
2. the weights placed on the diagonal of a dense M × M matrix W;
3. β = (Xᵀ (W X) + f_reg I)⁻¹ Xᵀ (W Y) with a column of ones appended to X (so the ridge
   also acts on the bias), by an explicit inverse;
4. the mean [x, 1] β, the gradient β without its last row, and the error covariance
   Errᵀ W Err / (tr W · (1 − D/M)) (floored at 1e-4; factor 1e-4 when M ≤ D) plus
   gradᵀ Σ grad (Eq. 17, 19).

The dense W makes one query cost O(M²): at M = 100 000 it would need 80 GB. Inputs are
used in raw units, as the authors' code did; the benchmark's inputs lie in the unit cube,
where raw and scaled distances agree. Kernel widths are taken from the model under test,
so both predict from the same kernels.
"""

from __future__ import annotations

import math

import numpy as np

#: The ridge of the authors' chain planner (``f_reg``).
F_REG = 1e-4


class AuthorsLWR:
    """Prediction of one query at a time over samples ``inputs (M, D)``, ``outputs (M, D_out)``.

    ``widths`` (M,) are the kernel widths c_k in input units.
    """

    def __init__(self, inputs: np.ndarray, outputs: np.ndarray, widths: np.ndarray):
        self.design = np.c_[inputs, np.ones(len(inputs))]  # X with the bias column
        self.outputs = np.asarray(outputs, float)
        self.widths = np.asarray(widths, float)

    def weights(self, x: np.ndarray, x_var: np.ndarray) -> np.ndarray:
        """W (M, M): the kernels' values at x on the diagonal of a dense matrix."""
        count, dim = self.design.shape[0], self.design.shape[1] - 1
        weight = np.diag(np.ones(count))
        for k in range(count):
            diff = x - self.design[k, :dim]
            width_sq = np.full(dim, self.widths[k] * self.widths[k]) + x_var
            weight[k, k] = math.exp(-0.5 * float(diff @ (diff / width_sq)))
        return weight

    def predict(self, x: np.ndarray, cov: np.ndarray):
        """Mean (D_out,), covariance (D_out, D_out) and Jacobian (D_out, D) at N(x, cov)."""
        design, outputs = self.design, self.outputs
        count, params = design.shape
        weight = self.weights(x, np.diag(cov))
        system = design.T @ (weight @ design) + F_REG * np.eye(params)
        beta = np.linalg.inv(system) @ (design.T @ (weight @ outputs))
        mean = np.r_[x, 1.0] @ beta
        grad = beta[:-1]
        divisor = np.trace(weight) * ((1.0 - params / count) if count > params else 1e-4)
        err = design @ beta - outputs
        error_cov = (err.T @ weight @ err) / max(divisor, 1e-4)
        return mean, error_cov + grad.T @ cov @ grad, grad.T
