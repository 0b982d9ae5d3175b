"""``random``: the best of K uniform action samples — a floor for comparisons."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from tddp.core.protocols import Planner, PluginConfig
from tddp.core.registry import planner
from tddp.core.task import Plan, Problem


@planner("random")
class RandomPlanner(Planner):
    """Samples ``samples`` action sequences within the bounds, keeps the best by J."""

    class Config(PluginConfig):
        # Bounded: the samples are one (K, actions) array, evaluated in one batch.
        samples: int = Field(
            default=100, ge=1, le=100_000, description="How many uniform samples (K)."
        )

    def plan(self, problem: Problem, database, rng: np.random.Generator) -> Plan:
        candidates = problem.random(rng, self.config.samples)
        result = problem.evaluate(candidates, gradient=False)
        best = int(np.argmax(result.value))
        return problem.to_plan(candidates[best], result.value[best], iterations=1, planner="random")
