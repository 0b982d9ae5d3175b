"""``random``: the best of K uniform action samples — a floor for comparisons."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from tddp.core.protocols import Planner, PluginConfig
from tddp.core.registry import planner
from tddp.core.task import Plan, Problem
from tddp.plugins.planners.batches import check_budget, scores


@planner("random")
class RandomPlanner(Planner):
    """Draws random action sequences within the bounds (``samples`` of them); keeps the best J."""

    class Config(PluginConfig):
        # Bounded: the samples are one (K, actions) array, scored in chunks (batches.py).
        samples: int = Field(
            default=100, ge=1, le=100_000, description="How many uniform samples (K)."
        )

    def __init__(self, config: PluginConfig, task=None):
        super().__init__(config, task)
        check_budget(task, "random")

    def plan(self, problem: Problem, database, rng: np.random.Generator) -> Plan:
        candidates = problem.random(rng, self.config.samples)
        values, _ = scores(problem, candidates)
        best = int(np.argmax(values))
        return problem.to_plan(candidates[best], values[best], iterations=1, planner="random")
