"""Planning from one stage: the choice of skills, and the cases every planner shares.

[`Task.plan`][tddp.Task.plan] runs `plan_selections`: each assignment of skills to the
selecting stages is planned in full and the best kept (the design's "enumerate, plan
each, keep the best"). `plan_problem` plans one [`Problem`][tddp.Problem]: with no action
left the plan is empty; while a model the plan depends on cannot predict yet, the
actions are uniform random; otherwise the planner chooses, and what it returns is
checked in its name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from tddp.core.evaluation import Criterion
from tddp.core.faults import blamed
from tddp.core.problem import Belief, Plan, Problem

if TYPE_CHECKING:
    from tddp.core.database import Database
    from tddp.core.graph import Graph


def plan_selections(
    graph: Graph,
    criterion: Criterion,
    stage: str,
    belief: Belief,
    planner,
    database: Database | None,
    rng: np.random.Generator,
) -> Plan:
    """The best plan over the assignments of skills from ``stage`` on.

    While a model cannot predict yet, one assignment is drawn at random (unless the
    planner queries no model). With several assignments, ``plan.info["selection_values"]``
    holds each one's predicted J.
    """
    choices = graph.selection_choices(stage)
    if (
        len(choices) > 1
        and not all(Problem(graph, criterion, stage, belief, c).ready for c in choices)
        and not getattr(planner, "model_free", False)
    ):
        # A model cannot predict yet: the skills are chosen at random too.
        choices = [choices[int(rng.integers(len(choices)))]]
    plan = None
    values = {}
    for choice in choices:
        problem = Problem(graph, criterion, stage, belief, choice)
        candidate = plan_problem(problem, planner, database, rng)
        values[",".join(f"{s}={b}" for s, b in choice.items())] = candidate.value
        if plan is None or candidate.value > plan.value or np.isnan(plan.value):
            plan = candidate
    if len(choices) > 1:
        plan.info["selection_values"] = values
    return plan


def plan_problem(problem: Problem, planner, database: Database | None, rng) -> Plan:
    """One problem's plan: empty, uniform random while a model is not ready, or the
    planner's, checked (a [`Plan`][tddp.Plan] with finite actions of the right size)."""
    if problem.dim == 0:
        value = problem.evaluate(np.zeros((1, 0)), gradient=False).value[0]
        return problem.to_plan(np.zeros(0), value)
    if not problem.ready and not getattr(planner, "model_free", False):
        waiting = problem.unready()
        what = (
            f"the learned model of {waiting[0]}"
            if len(waiting) == 1
            else f"the learned models of {', '.join(waiting[:-1])} and {waiting[-1]}"
        )
        return problem.to_plan(
            problem.random(rng, 1)[0],
            np.nan,
            random=True,
            fallback=f"{what} cannot predict yet (too few samples); the actions are uniform "
            "random within their bounds",
        )
    graph = problem.graph
    stage = problem.stage
    with blamed("planner", planner, f"stage {stage!r}"):
        plan = planner.plan(problem, database, rng)
        if not isinstance(plan, Plan):
            raise TypeError(f"plan() returned {type(plan).__name__}, not a tddp.Plan")
        # An action missing, of the wrong size or not finite fails here, in the
        # planner's name, rather than later in the environment or the database.
        if graph.stages[stage].action_dim and stage not in plan.actions:
            raise TypeError(f"the plan has no action for stage {stage!r}")
        for name, action in plan.actions.items():
            if not np.all(np.isfinite(graph.check_stage(name).action_vector(action))):
                raise ValueError(f"the action of stage {name!r} is not finite: {action}")
    plan.selections = dict(problem.selections)
    return plan
