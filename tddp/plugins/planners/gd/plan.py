"""PlanGD (Alg. 2) and its initial guess.

* `plan_gd`: a sequence of criteria, StepGD (a joint or a sequential sweep, option
  ``sweep``) repeated until no improvement or an iteration cap, the best plan under the
  evaluation criterion kept across criteria, Gaussian restart noise between equal
  criteria (line C). With the default ``hybrid`` step rule every criterion but the last
  takes AdaDelta steps and the last fine-tunes the best plan with the line search, whose
  sweeps also try a pattern move along the last two sweeps' displacement. A criterion
  that starts from the best plan re-scores that plan's stored rollout instead of
  querying the models.
* `initial_guess`: past action sequences from the database plus random samples,
  scored by the first criterion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tddp.core.evaluation import Criterion, ExpectedReward
from tddp.core.task import Problem
from tddp.plugins.planners.batches import scores
from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.joint import joint_step_gd
from tddp.plugins.planners.gd.references import ReferenceSearch
from tddp.plugins.planners.gd.step import (
    MIN_STEP,
    AdaDelta,
    criterion_rule,
    evaluate_point,
    rescore,
    step_gd,
)


@dataclass
class PlanGDResult:
    actions: np.ndarray
    value: float  # J under the evaluation criterion
    iterations: int
    evaluations: int
    history: list[dict[str, Any]] = field(default_factory=list)


def plan_gd(
    problem: Problem,
    criteria: list[tuple[str, Criterion]],
    initial: np.ndarray,
    options: GradientConfig,
    rng: np.random.Generator,
    search: ReferenceSearch | None = None,
    evaluation: Criterion | None = None,
) -> PlanGDResult:
    """Alg. 2 from ``initial`` (K,), over ``criteria`` [(name, criterion)]."""
    evaluation = evaluation or problem.criterion
    side = np.diff(problem.bounds, axis=1)[:, 0]
    actions = problem.clip(np.asarray(initial, float))
    # The best plan so far; its rollout lets the next criterion start there for free.
    best_point = evaluate_point(problem, actions, evaluation)
    best, best_value = best_point.actions, best_point.value
    iterations, evaluations = 0, 1
    from_best = True
    history = []
    # With one action stage both sweeps visit it once; Alg. 1's is the cheaper form.
    joint = options.sweep == "joint" and len(problem.plan_stages) > 1
    sweep = joint_step_gd if joint else step_gd
    for j, (name, criterion) in enumerate(criteria):
        last = j == len(criteria) - 1
        rule = criterion_rule(options, last)
        adadelta = (
            AdaDelta.start(problem.dim, options.adadelta_rho, options.adadelta_epsilon)
            if rule == "adadelta"
            else None
        )
        if from_best:
            point = rescore(problem, best_point, criterion)
        else:
            point = evaluate_point(problem, actions, criterion)
            evaluations += 1
        start_value, steps = point.value, 0
        scales = {s: options.initial_step for s in problem.plan_stages}
        move = older = None
        for _ in range(options.max_iterations):
            new, count = sweep(
                problem, criterion, point, options, search, adadelta, scales, rule, move
            )
            if rule == "linesearch" and options.extrapolate:
                # Stage by stage, the sweeps zigzag across a valley that couples stages;
                # over two sweeps the zigzag cancels and the displacement follows it.
                if new.value > point.value:
                    move = None if older is None else new.actions - older
                    older = point.actions
                else:
                    move = None
            evaluations += count
            steps += 1
            improved = new.value - point.value
            if improved <= 0:
                if rule == "linesearch" and max(scales.values(), default=0.0) > MIN_STEP:
                    continue  # retry with the smaller steps
                break
            point = new
            if improved < options.tolerance * (1.0 + abs(point.value)):
                break
        iterations += steps
        value = (
            point.value
            if criterion is evaluation
            else rescore(problem, point, evaluation, gradient=False).value
        )
        if value > best_value:
            best_point, best, best_value = point, point.actions.copy(), value
        history.append(
            {
                "criterion": name,
                "iterations": steps,
                "start": start_value,
                "end": point.value,
                "evaluation": value,
            }
        )
        following = criteria[j + 1][0] if j + 1 < len(criteria) else None
        # hybrid: the last criterion fine-tunes the best plan, so it starts there.
        fine_tuning = options.step_rule == "hybrid" and j + 2 == len(criteria)
        if following == name and options.restart_noise > 0 and not fine_tuning:  # line C
            actions = problem.clip(best + rng.normal(0.0, options.restart_noise * side))
            from_best = False
        else:
            actions, from_best = best.copy(), True
    return PlanGDResult(best, best_value, iterations, evaluations, history)


def initial_guess(
    problem: Problem,
    criterion: Criterion,
    rng: np.random.Generator,
    database=None,
    episodes: int = 10,
    min_reward: float | None = None,
    samples: int = 20,
    extra: np.ndarray | None = None,
):
    """The best of database action sequences and random samples under ``criterion``.

    Random samples fill up to ``samples`` candidates (at least one), after the database
    sequences and ``extra`` (M, K).

    Returns:
        ``(actions (K,), info)`` with ``info["database_candidates"]`` (how many
        candidates came from the database), ``info["candidates"]`` (how many were
        scored), ``info["from_database"]`` (whether the best one came from the database)
        and ``info["initial"]`` (the chosen sequence, K values).
    """
    from_db = problem.past_actions(database, episodes, min_reward)
    parts = [from_db]
    if extra is not None:
        parts.append(extra)
    have = sum(len(p) for p in parts)
    parts.append(problem.random(rng, max(samples - have, 1)))
    candidates = np.concatenate(parts, axis=0)
    values, _ = scores(problem, candidates, criterion)
    best = int(np.argmax(values))
    return candidates[best].copy(), {
        "database_candidates": len(from_db),
        "candidates": len(candidates),
        "from_database": bool(best < len(from_db)),
        "initial": candidates[best].tolist(),
    }


def make_criteria(
    problem: Problem,
    names: tuple[str, ...],
    search: ReferenceSearch | None,
    form: str = "chained",
):
    """[(name, Criterion)] for the names of a criteria list; ``ref`` in the reference
    ``form`` (``chained`` or ``one_step``)."""
    out = []
    task_criterion = problem.criterion
    f_ucb = getattr(task_criterion, "f_ucb", 1.0)
    reference = None
    for name in names:
        if name == "ref":
            if reference is None:
                reference = search.criterion(
                    list(problem.stages),
                    form,
                    list(problem.plan_stages),
                )
            out.append((name, reference))
        elif name == "evaluation":
            out.append((name, task_criterion))
        elif name == getattr(task_criterion, "name", None):
            out.append((name, task_criterion))
        else:
            out.append((name, ExpectedReward(name, f_ucb)))
    return out
