"""``ilqr``: Gauss-Newton steps on the expected criterion through the stage graph.

Beyond the paper, whose planner takes first-order steps. Each iteration expands J
around the plan with the models' Jacobians (``ilqr_expansion``: the Gauss-Newton
quadratic, branches and merges included, the Eq. 3/4 terms of the criterion included),
solves the box-constrained step with projected Newton (``ilqr_boxqp``, as
crocoddyl's BoxDDP) under Levenberg–Marquardt regularisation μI on the range-scaled
actions, and line-searches the step on the true expected J (all step lengths in one
batched evaluation). The regularisation follows crocoddyl's schedule: divided by
``regularisation_factor`` after a long accepted step, multiplied by it after a
rejected or very short one or when the regularised Hessian is not positive definite.

The step is *condensed*: the quadratic is assembled over all K plan actions at once
(sensitivities O(N·D²·K), a K×K box QP), which is exact for DAGs with merges, where a
stage-wise Riccati recursion would need joint value functions of the merged stages.
The start is the best of past action sequences (``database_init``) and
``init_samples`` random ones under J.

Bifurcations enter the quadratic through their probabilities' Jacobians
(``ilqr_expansion``); selections are enumerated by ``Task.plan``, which hands this planner
one problem per assignment of skills, as it does every planner.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from tddp.core.protocols import Planner, PluginConfig
from tddp.core.registry import planner
from tddp.core.task import Plan, Problem
from tddp.plugins.planners.batches import check_budget, scores
from tddp.plugins.planners.ilqr_boxqp import box_qp
from tddp.plugins.planners.ilqr_expansion import gauss_newton

#: A step this long (fraction of the Newton step) or longer lowers the regularisation;
#: this short or shorter raises it (crocoddyl's th_stepdec / th_stepinc).
LONG_STEP, SHORT_STEP = 0.5, 0.01


@planner("ilqr")
class GaussNewtonPlanner(Planner):
    """Box-constrained, regularised Gauss-Newton iterations with a line search on J."""

    class Config(PluginConfig):
        max_iterations: int = Field(
            default=50, ge=1, description="Gauss-Newton expansions at most."
        )
        tolerance: float = Field(
            default=1e-9,
            ge=0,
            description="Stop when the step's predicted improvement is below tolerance·(1+|J|).",
        )
        regularisation: float = Field(
            default=1e-6, gt=0, description="First μ (range-scaled actions)."
        )
        regularisation_factor: float = Field(
            default=10.0, gt=1, description="μ is multiplied or divided by this."
        )
        regularisation_min: float = Field(default=1e-9, gt=0, description="Smallest μ.")
        regularisation_max: float = Field(
            default=1e9, gt=0, description="Give up when μ exceeds this."
        )
        line_search: int = Field(
            default=10, ge=1, description="Step lengths tried: 1, 1/2, …, 2^-(n-1)."
        )
        accept_ratio: float = Field(
            default=0.1,
            ge=0,
            lt=1,
            description="Accept a step when its true improvement is at least this "
            "fraction of the quadratic's prediction.",
        )
        database_init: bool = Field(
            default=True, description="Start from the best past action sequence if better."
        )
        init_episodes: int = Field(default=10, ge=0, description="Past episodes read.")
        init_min_reward: float | None = Field(
            default=None, description="Only episodes with at least this reward."
        )
        init_samples: int = Field(
            default=20, ge=1, description="Random action sequences scored for the start."
        )
        starts: int = Field(
            default=1,
            ge=1,
            description="Iterate from this many of the best scored sequences; keep the best.",
        )

    def __init__(self, config: PluginConfig, task=None):
        super().__init__(config, task)
        check_budget(task, "ilqr")

    def plan(self, problem: Problem, database, rng: np.random.Generator) -> Plan:
        best = None
        for start, from_database in self.starts(problem, database, rng):
            actions, value, info = self.iterate(problem, start)
            if best is None or value > best[1]:
                info["from_database"] = from_database
                best = actions, value, info
        actions, value, info = best
        return problem.to_plan(
            actions, value, iterations=info["iterations"], planner="ilqr", info=info
        )

    def starts(
        self, problem: Problem, database, rng: np.random.Generator
    ) -> list[tuple[np.ndarray, bool]]:
        """The ``starts`` best of past and random action sequences under J: [(actions (K,),
        whether it came from the database)], best first."""
        config = self.config
        past = np.zeros((0, problem.dim))
        if config.database_init:
            past = problem.past_actions(database, config.init_episodes, config.init_min_reward)
        candidates = np.concatenate([past, problem.random(rng, config.init_samples)])
        values, _ = scores(problem, candidates)
        order = np.argsort(-values, kind="stable")[: config.starts]
        return [(candidates[i].copy(), bool(i < len(past))) for i in order]

    def iterate(
        self, problem: Problem, actions: np.ndarray
    ) -> tuple[np.ndarray, float, dict[str, Any]]:
        """Gauss-Newton iterations from ``actions`` (K,). Returns (actions, J, info)."""
        config = self.config
        low, high = problem.bounds[:, 0], problem.bounds[:, 1]
        side = high - low
        alphas = 0.5 ** np.arange(config.line_search)
        mu = config.regularisation
        quadratic = gauss_newton(problem, actions)
        start_value = quadratic.value
        iterations, evaluations, accepted, stop = 0, 1, 0, "max_iterations"
        while iterations < config.max_iterations:
            iterations += 1
            # Range-scaled units z = a / side make μ and the tolerance unit-free.
            gradient = quadratic.gradient * side
            hessian = quadratic.hessian * side[:, None] * side[None, :]
            qp = box_qp(
                mu * np.eye(problem.dim) - hessian,
                -gradient,
                (low - actions) / side,
                (high - actions) / side,
            )
            if not qp.positive_definite:
                mu *= config.regularisation_factor
                if mu > config.regularisation_max:
                    stop = "regularisation"
                    break
                continue
            step = qp.x
            linear, curvature = gradient @ step, step @ hessian @ step
            predicted = alphas * linear + 0.5 * alphas**2 * curvature
            if predicted[0] <= config.tolerance * (1.0 + abs(quadratic.value)):
                stop = "converged"
                break
            candidates = problem.clip(actions + alphas[:, None] * (step * side))
            values, _ = scores(problem, candidates)
            evaluations += len(candidates)
            gain = values - quadratic.value
            good = np.flatnonzero((gain > 0) & (gain >= config.accept_ratio * predicted))
            if len(good) == 0:
                mu *= config.regularisation_factor
                if mu > config.regularisation_max:
                    stop = "regularisation"
                    break
                continue
            k = int(good[0])
            if alphas[k] >= LONG_STEP:
                mu = max(mu / config.regularisation_factor, config.regularisation_min)
            elif alphas[k] <= SHORT_STEP:
                mu *= config.regularisation_factor
            actions = candidates[k]
            quadratic = gauss_newton(problem, actions)
            evaluations += 1
            accepted += 1
        return (
            actions,
            quadratic.value,
            {
                "iterations": iterations,
                "accepted": accepted,
                "evaluations": evaluations,
                "start": start_value,
                "regularisation": mu,
                "stop": stop,
            },
        )
