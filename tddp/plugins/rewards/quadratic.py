"""``quadratic``: R = −Σᵢ wᵢ (xᵢ − tᵢ)², exact gradient and Hessian."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from tddp.core.protocols import PluginConfig, Reward
from tddp.core.registry import reward


def named_vector(values: dict[str, float], names, default: float, what: str) -> np.ndarray:
    unknown = [k for k in values if k not in names]
    if unknown:
        raise ValueError(
            f"{what} names {unknown} are not dimensions of this stage ({', '.join(names)})"
        )
    return np.array([float(values.get(n, default)) for n in names])


@reward("quadratic")
class QuadraticReward(Reward):
    """Penalises the distance to a target; dimensions without a weight get ``default_weight``."""

    class Config(PluginConfig):
        target: dict[str, float] = Field(
            default_factory=dict, description="Target per dimension (default 0)."
        )
        weight: dict[str, float] = Field(default_factory=dict, description="Weight per dimension.")
        default_weight: float = Field(
            default=0.0,
            description="Weight of dimensions missing from `weight` (1.0 when `weight` is empty).",
        )

    def __init__(self, config: Config, context=None):
        super().__init__(config, context)
        names = context.state_names if context is not None else tuple(config.target)
        default = config.default_weight if config.weight else (config.default_weight or 1.0)
        self.target = named_vector(config.target, names, 0.0, "target")
        self.weight = named_vector(config.weight, names, default, "weight")

    def value(self, x):
        return -np.sum(self.weight * (x - self.target) ** 2, axis=-1)

    def expansion(self, x):
        value = self.value(x)
        gradient = -2.0 * self.weight * (x - self.target)
        hessian = np.broadcast_to(np.diag(-2.0 * self.weight), x.shape[:1] + (x.shape[1],) * 2)
        return value, gradient, hessian
