"""The ``friction`` model: where a sliding object stops under Coulomb friction."""

import numpy as np
from pydantic import Field

import tddp


@tddp.model("friction")
class Friction(tddp.Model):
    """x_stop = x + v·|v| / (2·mu·g): an object at x moving at v slides to a stop.

    Input (B, 2) = [x, v] (one stage with two state dimensions, or two stages with one
    each); output (B, 1). The Jacobian is exact, so ``check_model`` compares it with
    central differences.
    """

    class Config(tddp.PluginConfig):
        mu: float = Field(0.3, gt=0, description="Friction coefficient.")
        g: float = Field(9.81, gt=0, description="Gravity (m/s²).")
        noise: float = Field(1e-4, ge=0, description="Variance of the stopping point (m²).")

    def __init__(self, config, context=None):
        super().__init__(config, context)
        if context is not None and (context.input_dim, context.output_dim) != (2, 1):
            raise ValueError(
                f"friction maps [x, v] to x_stop: needs 2 inputs and 1 output, got "
                f"{context.input_dim} inputs ({', '.join(context.input_names)}) and "
                f"{context.output_dim} outputs"
            )

    def predict(self, mean, cov):
        x, v = mean[:, 0], mean[:, 1]
        scale = 1.0 / (2.0 * self.config.mu * self.config.g)
        out = (x + scale * v * np.abs(v))[:, None]
        jacobian = np.stack([np.ones_like(v), 2.0 * scale * np.abs(v)], axis=1)[:, None, :]
        out_cov = jacobian @ cov @ jacobian.transpose(0, 2, 1) + self.config.noise
        return out, out_cov, jacobian
