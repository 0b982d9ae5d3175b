"""``random``: the best of K uniform action samples — a floor for comparisons."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from tddp.core.protocols import Planner
from tddp.core.registry import PluginConfig, planner


@planner("random")
class RandomPlanner(Planner):
    """Samples ``samples`` action sequences within the bounds, keeps the best by J."""

    class Config(PluginConfig):
        samples: int = Field(default=100, ge=1, description="How many uniform samples (K).")

    def plan(self, problem, stage, belief, database, rng):
        candidates = problem.random(rng, self.config.samples)
        if not problem.ready:
            return problem.to_plan(candidates[0], np.nan, random=True, planner="random")
        result = problem.evaluate(candidates, gradient=False)
        best = int(np.argmax(result.value))
        return problem.to_plan(candidates[best], result.value[best], iterations=1, planner="random")
