"""``cma``: CMA-ES (pycma ask/tell) over the concatenated bounded actions — the baseline.

The search runs in range-scaled units u ∈ [0, 1]^K (a = low + u·range) with pycma's
bounds handling, maximises the same J the gradient planner does, and evaluates each
population in one batched call. CMA/DBInit starts from the best past action sequence
(scored by J), CMA/NoDBInit from a uniform random one.
"""

from __future__ import annotations

import warnings

import cma
import numpy as np
from pydantic import Field

from tddp.core.protocols import Planner, PluginConfig
from tddp.core.registry import planner
from tddp.core.task import Plan, Problem
from tddp.plugins.planners.batches import check_budget, scores


@planner("cma")
class CMAPlanner(Planner):
    """Maximises J with CMA-ES from a database or random start."""

    class Config(PluginConfig):
        population: int | None = Field(
            default=None, ge=2, le=10_000, description="Population size (default pycma's 4+3·ln K)."
        )
        budget: int = Field(
            default=300, ge=1, description="Most J evaluations (the authors' maxfevals)."
        )
        sigma: float = Field(
            default=0.5,
            gt=0,
            le=10,
            description="Initial step, as a fraction of each action range (at most 10).",
        )
        diagonal: bool = Field(
            default=False, description="Diagonal covariance only (pycma CMA_diagonal)."
        )
        database_init: bool = Field(
            default=True, description="Start from the best past action sequence."
        )
        init_episodes: int = Field(
            default=10, ge=0, description="Best episodes read for the start."
        )
        init_min_reward: float | None = Field(
            default=None, description="Only episodes with at least this reward."
        )
        tolerance: float = Field(
            default=1e-8, ge=0, description="pycma tolfun: stop when J varies less."
        )

    def __init__(self, config: PluginConfig, task=None):
        super().__init__(config, task)
        check_budget(task, "cma")

    def plan(self, problem: Problem, database, rng: np.random.Generator) -> Plan:
        config = self.config
        low, side = problem.bounds[:, 0], np.diff(problem.bounds, axis=1)[:, 0]
        start = problem.random(rng, 1)
        from_database = False
        if config.database_init:
            past = problem.past_actions(database, config.init_episodes, config.init_min_reward)
            if len(past):
                values, _ = scores(problem, past)
                start, from_database = past[[int(np.argmax(values))]], True
        # pycma's handling of 1-D problems with bounds fails; a 2nd, ignored coordinate
        # keeps the same search.
        width = max(problem.dim, 2)
        x0 = np.full(width, 0.5)
        x0[: problem.dim] = (start[0] - low) / side
        options = {
            "bounds": [[0.0] * width, [1.0] * width],
            "maxfevals": config.budget,
            "seed": int(rng.integers(1, 2**31 - 1)),
            "verbose": -9,
            "tolfun": config.tolerance,
            "CMA_diagonal": config.diagonal,
        }
        if config.population is not None:
            options["popsize"] = config.population
        best_u, best_value, evaluations, iterations = x0[: problem.dim], -np.inf, 0, 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            search = cma.CMAEvolutionStrategy(x0, config.sigma, options)
            while not search.stop() and evaluations + search.popsize <= config.budget:
                asked = search.ask()
                population = np.clip(np.array(asked)[:, : problem.dim], 0.0, 1.0)
                values, _ = scores(problem, low + population * side)
                search.tell(asked, list(-values))  # pycma minimises
                evaluations += len(population)
                iterations += 1
                i = int(np.argmax(values))
                if values[i] > best_value:
                    best_u, best_value = population[i], float(values[i])
        return problem.to_plan(
            low + best_u * side,
            best_value,
            iterations=iterations,
            planner="cma",
            info={
                "evaluations": evaluations,
                "from_database": from_database,
                "stop": {k: str(v) for k, v in search.stop().items()},
            },
        )
