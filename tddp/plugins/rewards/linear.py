"""``linear``: R = Σᵢ wᵢ xᵢ."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from tddp.core.protocols import PluginConfig, Reward
from tddp.core.registry import reward
from tddp.plugins.rewards.quadratic import named_vector


@reward("linear")
class LinearReward(Reward):
    """A weighted sum of the stage's dimensions (missing weights are 0)."""

    class Config(PluginConfig):
        weight: dict[str, float] = Field(description="Weight per dimension (default 0).")
        offset: float = Field(default=0.0, description="Constant added to R.")

    def __init__(self, config: Config, context=None):
        super().__init__(config, context)
        names = context.state_names if context is not None else tuple(config.weight)
        self.weight = named_vector(config.weight, names, 0.0, "weight")

    def value(self, x):
        return x @ self.weight + self.config.offset

    def expansion(self, x):
        batch, dim = x.shape
        return (
            self.value(x),
            np.broadcast_to(self.weight, (batch, dim)),
            np.zeros((batch, dim, dim)),
        )
