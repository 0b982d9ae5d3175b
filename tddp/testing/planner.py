"""``check_planner``: the planner protocol on a task, from one stage's state."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from tddp.core.database import Database
    from tddp.core.task import Task


@dataclass
class PlannerReport:
    """What [`check_planner`][tddp.testing.check_planner] ran; every check it names passed."""

    stage: str
    value: float
    actions: dict[str, dict[str, float]]
    checks: list[str] = field(default_factory=list)


def _fail(what: str) -> None:
    raise AssertionError(f"check_planner: {what}")


def check_planner(
    task: Task,
    block: Mapping[str, Any],
    stage: str,
    state: Mapping[str, float] | np.ndarray,
    *,
    seed: int = 0,
    database: Database | None = None,
) -> PlannerReport:
    """Check the planner ``block`` names on ``task`` from ``stage``; raise AssertionError.

    Plans twice, each with a fresh planner and the same ``seed``, and requires: an action
    for every action stage from ``stage`` on, named as the stages declare; finite actions
    within their bounds; a finite predicted J (the task's models must be ready; not asked
    of a ``model_free`` planner, which predicts none); the
    ``Plan``'s flat ``vector`` equal to its actions; and the same plan both times.

    Args:
        task: the [`Task`][tddp.Task] to plan on.
        block: the planner block, ``{"plugin": name, **options}``.
        stage: the stage planned from.
        state: its state, ``{dimension: value}`` or a vector (D,).
        seed: the seed of both plans.
        database: past episodes the planner may read, or ``None``.

    Returns:
        A [`PlannerReport`][tddp.testing.PlannerReport] with the plan and the checks run.
    """
    plans = [
        task.plan(stage, state, database=database, seed=seed, planner=task.planner(block))
        for _ in range(2)
    ]
    plan = plans[0]
    problem = task.problem(stage, task.belief(stage, state))
    if set(plan.actions) != set(problem.plan_stages):
        _fail(f"planned the actions of {sorted(plan.actions)}, expected {problem.plan_stages}")
    report = PlannerReport(stage, float(plan.value), plan.actions)
    for name in problem.plan_stages:
        info = task.graph.stages[name]
        if list(plan.actions[name]) != list(info.action_names):
            _fail(
                f"stage {name!r}: actions {list(plan.actions[name])}, expected {info.action_names}"
            )
        values = np.array([plan.actions[name][a] for a in info.action_names], float)
        if not np.all(np.isfinite(values)):
            _fail(f"stage {name!r}: actions are not finite: {values.tolist()}")
        low, high = info.action_bounds[:, 0], info.action_bounds[:, 1]
        if np.any(values < low) or np.any(values > high):
            _fail(
                f"stage {name!r}: actions {values.tolist()} leave their bounds "
                f"{info.action_bounds.tolist()}"
            )
    report.checks += ["every action stage", "finite", "within bounds"]
    # A model-free planner predicts no J (NaN); every other one must predict a finite J.
    if not getattr(type(task.planner(block)), "model_free", False):
        if plan.random or not np.isfinite(plan.value):
            _fail(
                f"the plan's value is {plan.value} (random: {plan.random}); are the models ready?"
            )
        report.checks.append("finite value")
    if problem.dim and not np.array_equal(
        plan.vector,
        problem.join({s: np.array(list(plan.actions[s].values())) for s in problem.plan_stages})[0],
    ):
        _fail(f"plan.vector {plan.vector.tolist()} differs from its actions")
    report.checks.append("vector matches actions")
    same_value = plans[1].value == plan.value or (np.isnan(plans[1].value) and np.isnan(plan.value))
    if plans[1].actions != plan.actions or not same_value:
        _fail(
            f"two plans with seed {seed} differ: {plan.actions} (J {plan.value}) and "
            f"{plans[1].actions} (J {plans[1].value})"
        )
    report.checks.append("deterministic for a seed")
    return report
