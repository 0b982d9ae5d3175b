"""``function`` models: a plain function f(x, a) -> next state, linearised (Eq. 18, 19).

From Python, ``{"plugin": "function", "f": callable}``; a task file cannot hold code, so
there register the function with ``@tddp.function_model("name")`` and use ``name``.
The Jacobian is by central differences unless one is given; the output covariance is
J Σ Jᵀ + noise.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field

from tddp.core.protocols import Model, PluginConfig
from tddp.core.registry import model, register_function
from tddp.plugins.models.linear import noise_matrix

#: Central-difference step, relative to 1 + |input|.
RELATIVE_STEP = 1e-6


def central_jacobian(
    function: Callable[[np.ndarray], np.ndarray],
    mean: np.ndarray,
    relative_step: float = RELATIVE_STEP,
) -> np.ndarray:
    """d function / d input at ``mean`` (B, D_in) -> (B, D_out, D_in), in one batched call."""
    batch, dim = mean.shape
    steps = relative_step * (1.0 + np.abs(mean))  # (B, D)
    eye = np.eye(dim)
    points = np.concatenate(
        [mean[:, None, :] + steps[:, :, None] * eye, mean[:, None, :] - steps[:, :, None] * eye],
        axis=1,
    )
    values = np.asarray(function(points.reshape(-1, dim)), float).reshape(batch, 2 * dim, -1)
    diff = (values[:, :dim] - values[:, dim:]) / (2.0 * steps[:, :, None])
    return np.transpose(diff, (0, 2, 1))


class FunctionModel(Model):
    """A model from ``f(x (B, D_x), a (B, D_a)) -> (B, D_out)``."""

    function: Callable | None = None
    jacobian_function: Callable | None = None

    class Config(PluginConfig):
        noise: float | list[float] | list[list[float]] | None = Field(
            default=None, description="Process noise covariance: scalar, diagonal or matrix."
        )

    def __init__(self, config, context=None):
        super().__init__(config, context)
        self.f = getattr(config, "f", None) or type(self).function
        self.jac = getattr(config, "jacobian", None) or type(self).jacobian_function
        if self.f is None:
            raise ValueError("no function given")
        if context is not None:
            self.state_dim, out_dim = context.state_dim, context.output_dim
        else:
            self.state_dim, out_dim = getattr(config, "state_dim", None), None
        self.out_dim = out_dim
        self.noise = None if out_dim is None else noise_matrix(config.noise, out_dim)

    def _call(self, inputs: np.ndarray) -> np.ndarray:
        state_dim = self.state_dim if self.state_dim is not None else inputs.shape[1]
        out = np.asarray(self.f(inputs[:, :state_dim], inputs[:, state_dim:]), float)
        return out.reshape(inputs.shape[0], -1)

    def predict(self, mean, cov):
        mean_out = self._call(mean)
        if self.out_dim is not None and mean_out.shape[1] != self.out_dim:
            raise ValueError(
                f"the function returned {mean_out.shape[1]} values; the stage has {self.out_dim}"
            )
        if self.jac is not None:
            state_dim = self.state_dim if self.state_dim is not None else mean.shape[1]
            jac = np.asarray(self.jac(mean[:, :state_dim], mean[:, state_dim:]), float)
            jac = jac.reshape(mean.shape[0], mean_out.shape[1], mean.shape[1])
        else:
            jac = central_jacobian(self._call, mean)
        cov_out = jac @ cov @ np.transpose(jac, (0, 2, 1))
        if self.noise is not None:
            cov_out = cov_out + self.noise
        return mean_out, cov_out, jac


@model("function")
class CallableModel(FunctionModel):
    """``function``: the callable given in the block (Python only)."""

    class Config(FunctionModel.Config):
        f: Callable[..., Any] = Field(description="f(x (B, D_x), a (B, D_a)) -> (B, D_out).")
        jacobian: Callable[..., Any] | None = Field(
            default=None, description="Optional exact Jacobian (B, D_out, D_x + D_a)."
        )
        state_dim: int | None = Field(
            default=None, description="Only outside a task: how many inputs are states."
        )


def function_model(name: str, jacobian: Callable | None = None):
    """Decorator: register ``f(x, a) -> next state`` as model plugin ``name``.

    Its options are those of ``function`` without ``f`` (``noise``). Jacobians are by
    central differences unless ``jacobian(x, a) -> (B, D_out, D_in)`` is given.
    """

    def wrap(f: Callable) -> Callable:
        jac = staticmethod(jacobian) if jacobian else None
        f.model_class = register_function("model", name, FunctionModel, f, jacobian_function=jac)
        return f

    return wrap
