"""``gd``: the paper's planner — reference states, PlanGD/StepGD and exploration noise.

Every ablation of Sec. IV-A and IV-B is an option (see docs/planning.md):
Grad/Light ``criteria: [ref, evaluation]``; Grad/Single ``criteria: [evaluation]``;
Grad/NoRef ``references: false``; Grad/NoDBInit ``database_init: false``;
Sum/Grad/NoNoise ``noise: false``; UCB/Grad ``evaluation: {kind: ucb}`` in the task.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from tddp.core.plan_gd import PlanGDOptions, select_actions
from tddp.core.protocols import Planner
from tddp.core.references import ReferenceSearch
from tddp.core.registry import PluginConfig, planner

_D = PlanGDOptions()
Criterion = Literal["ref", "sum", "ucb", "evaluation"]


@planner("gd")
class GradientPlanner(Planner):
    """Reference search (Alg. 3), then PlanGD (Alg. 2) over StepGD (Alg. 1), then noise."""

    class Config(PluginConfig):
        criteria: list[Criterion] = Field(
            default=list(_D.criteria),
            min_length=1,
            description="Criteria sequence of PlanGD; `evaluation` is the task's own "
            "criterion; must end with an evaluation criterion.",
        )
        references: bool = Field(
            default=_D.references,
            description="Reference states: the `ref` criterion and reference candidates.",
        )
        reference_candidates: int = Field(
            default=_D.reference_candidates,
            ge=0,
            description="Best references used as extra gradient candidates (0 = only ∂J/∂a).",
        )
        points: int = Field(default=_D.points, ge=1, description="Reference points per stage.")
        database_points: int = Field(
            default=_D.database_points,
            ge=0,
            description="Points replaced by database samples before each plan.",
        )
        random_points: int = Field(
            default=_D.random_points,
            ge=0,
            description="Points replaced by random ones before each plan.",
        )
        reference_rounds: int = Field(
            default=_D.reference_rounds, ge=0, description="StepGDRef sweeps per plan."
        )
        reference_weight: float = Field(
            default=_D.reference_weight,
            gt=0,
            description="Scale of W_rs = weight · diag(1/box range²).",
        )
        reference_step: float = Field(
            default=_D.reference_step,
            gt=0,
            description="First StepGDRef step (fraction of the box); halved up to 4 times.",
        )
        database_init: bool = Field(
            default=_D.database_init, description="Initial guess from past episodes."
        )
        init_episodes: int = Field(
            default=_D.init_episodes, ge=0, description="Best episodes read for the guess."
        )
        init_min_reward: float | None = Field(
            default=_D.init_min_reward, description="Only episodes with at least this reward."
        )
        init_samples: int = Field(
            default=_D.init_samples,
            ge=1,
            description="Random action sequences scored alongside the database ones.",
        )
        step_rule: Literal["hybrid", "linesearch", "fixed", "adadelta"] = Field(
            default=_D.step_rule,
            description="hybrid: AdaDelta for every criterion but the last, which "
            "fine-tunes the best plan with the line search; linesearch: normalised "
            "directions at initial_step·shrink^k, k < tries, one batch; fixed: normalised "
            "step `step`; adadelta.",
        )
        step: float = Field(
            default=_D.step, gt=0, description="Fixed step (fraction of the action range)."
        )
        initial_step: float = Field(
            default=_D.initial_step,
            gt=0,
            description="Largest line-search step (fraction of range).",
        )
        shrink: float = Field(default=_D.shrink, gt=0, lt=1, description="Line-search step ratio.")
        tries: int = Field(default=_D.tries, ge=1, description="Line-search step sizes.")
        extrapolate: bool = Field(
            default=_D.extrapolate,
            description="The line search also tries the plan moved by 1, 2 and 4 times "
            "its displacement over the last two sweeps, in the same batch.",
        )
        adadelta_rho: float = Field(default=_D.adadelta_rho, gt=0, lt=1)
        adadelta_epsilon: float = Field(default=_D.adadelta_epsilon, gt=0)
        max_iterations: int = Field(
            default=_D.max_iterations, ge=1, description="StepGD sweeps per criterion at most."
        )
        tolerance: float = Field(
            default=_D.tolerance,
            ge=0,
            description="Stop a criterion when a sweep improves it by less than "
            "tolerance·(1+|value|).",
        )
        restart_noise: float = Field(
            default=_D.restart_noise,
            ge=0,
            description="Std (fraction of range) of the restart noise between equal criteria.",
        )
        noise: bool = Field(
            default=_D.noise, description="Exploration noise after planning (Sec. II-G)."
        )
        noise_coefficient: float = Field(
            default=_D.noise_coefficient,
            ge=0,
            description="Noise std = min(coefficient·√Σvar[R_n], cap) × action range.",
        )
        noise_cap: float = Field(default=_D.noise_cap, ge=0)

        @field_validator("criteria")
        @classmethod
        def _ends_with_evaluation(cls, value):
            if value[-1] == "ref":
                raise ValueError(
                    "the last criterion must be an evaluation criterion "
                    "('evaluation', 'sum' or 'ucb'), not 'ref'"
                )
            return value

    def __init__(self, config, task=None):
        super().__init__(config, task)
        values = config.model_dump()
        values["criteria"] = tuple(values["criteria"])
        self.options = PlanGDOptions(**values)
        self.search: ReferenceSearch | None = None
        if self.options.references and task is not None:
            self.search = self._new_search(task.graph)

    def _new_search(self, graph) -> ReferenceSearch:
        return ReferenceSearch(
            graph, self.options.points, self.options.reference_weight, self.options.reference_step
        )

    def state(self) -> dict[str, np.ndarray]:
        """The reference states kept between plans (persisted by the learning loop)."""
        return self.search.state() if self.search is not None else {}

    def restore(self, state) -> None:
        if self.search is not None:
            self.search.restore(state)

    def plan(self, problem, stage, belief, database, rng):
        if problem.dim == 0:  # nothing left to choose
            value = problem.evaluate(np.zeros((1, 0)), gradient=False).value[0]
            return problem.to_plan(np.zeros(0), value, planner="gd")
        if not problem.ready:
            return problem.to_plan(problem.random(rng, 1)[0], np.nan, random=True, planner="gd")
        if self.options.references and (
            self.search is None or self.search.graph is not problem.graph
        ):
            self.search = self._new_search(problem.graph)
        actions, value, iterations, info = select_actions(
            problem, self.options, rng, self.search, database
        )
        return problem.to_plan(actions, value, iterations=iterations, planner="gd", info=info)
