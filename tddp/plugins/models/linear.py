"""``linear``: next = A·x + B·a + c with covariance A·Σ·Aᵀ + noise (exact Jacobians)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from tddp.core.protocols import Model, PluginConfig
from tddp.core.registry import model


def noise_matrix(noise, dim: int, what: str = "noise") -> np.ndarray:
    """A covariance from a scalar (σ² on the diagonal), a list (diagonal) or a matrix."""
    if noise is None:
        return np.zeros((dim, dim))
    array = np.asarray(noise, float)
    if array.ndim == 0:
        array = np.eye(dim) * float(array)
    elif array.ndim == 1:
        array = np.diag(array)
    if array.shape != (dim, dim):
        raise ValueError(
            f"{what} must be a scalar, {dim} values or a {dim}x{dim} matrix, "
            f"got shape {array.shape}"
        )
    if not np.allclose(array, array.T) or np.linalg.eigvalsh(array).min() < -1e-12:
        raise ValueError(f"{what} must be a symmetric positive semi-definite matrix")
    return array


@model("linear")
class LinearModel(Model):
    """x' = A x + B a + c, where x and a are the input stages' states and actions."""

    class Config(PluginConfig):
        A: list[list[float]] = Field(description="State matrix (D_out x D_x).")
        B: list[list[float]] | None = Field(
            default=None, description="Action matrix (D_out x D_a); required with actions."
        )
        c: list[float] | None = Field(default=None, description="Offset (D_out); default 0.")
        noise: float | list[float] | list[list[float]] | None = Field(
            default=None, description="Process noise covariance: scalar, diagonal or matrix."
        )

    def __init__(self, config: Config, context=None):
        super().__init__(config, context)
        a = np.asarray(config.A, float)
        if a.ndim != 2:
            raise ValueError(f"A must be a matrix (a list of rows), got shape {a.shape}")
        out_dim = a.shape[0]
        state_dim = context.state_dim if context is not None else a.shape[1]
        action_dim = (
            context.action_dim
            if context is not None
            else (np.asarray(config.B).shape[1] if config.B is not None else 0)
        )
        if context is not None and out_dim != context.output_dim:
            raise ValueError(
                f"A has {out_dim} rows but stage {context.output!r} has {context.output_dim} "
                f"state dimensions ({', '.join(context.output_names)})"
            )
        if a.shape[1] != state_dim:
            raise ValueError(
                f"A has {a.shape[1]} columns but the input states have {state_dim} dimensions"
            )
        if config.B is None:
            if action_dim:
                raise ValueError(
                    f"the inputs have {action_dim} action dimension(s); give B "
                    f"({out_dim} x {action_dim})"
                )
            b = np.zeros((out_dim, 0))
        else:
            b = np.asarray(config.B, float)
            if b.shape != (out_dim, action_dim):
                raise ValueError(f"B must be {out_dim} x {action_dim}, got shape {b.shape}")
        c = np.zeros(out_dim) if config.c is None else np.asarray(config.c, float)
        if c.shape != (out_dim,):
            raise ValueError(f"c must have {out_dim} values, got {c.shape[0]}")
        self.matrix = np.concatenate([a, b], axis=1)  # (D_out, D_in)
        self.offset = c
        self.noise = noise_matrix(config.noise, out_dim)

    def predict(self, mean, cov):
        mean_out = mean @ self.matrix.T + self.offset
        cov_out = self.matrix @ cov @ self.matrix.T + self.noise
        jacobian = np.broadcast_to(self.matrix, (mean.shape[0],) + self.matrix.shape)
        return mean_out, cov_out, jacobian
