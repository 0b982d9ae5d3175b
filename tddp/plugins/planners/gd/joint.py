"""StepGD with a joint sweep: every action stage moves at once, O(N) per sweep.

One forward and one backward pass (Eq. 9, 10) give ∂J/∂a_n of every stage at once, so a
sweep can update all stages from that one evaluation, as DDP's forward pass does, instead
of re-evaluating the plan after each stage (``sweep: sequential``, Alg. 1 as written,
O(N²) per sweep). The candidates keep Alg. 1's ingredients: per stage the evaluation
gradient and the ``reference_candidates`` best reference directions (lines A and B),
range-scaled; candidate c moves every stage along its own c-th direction. With the line
search and ``fixed`` rule each candidate comes in two scalings, each times every step
size: *per stage* (every stage moves the step along its unit direction, as Alg. 1
normalises each stage) and *joint* (the stages keep their gradients' proportions, the
stage with the largest gradient moving the step). AdaDelta steps are per coordinate and
need no scaling; they are tried whole and times ``shrink`` (one failed joint step would
otherwise end the criterion). The pattern move
(``extrapolate``) and the step-size memory are shared by the whole plan. All candidates
are one batched evaluation; the best is kept if it improves the criterion, so a sweep
never makes the plan worse.
"""

from __future__ import annotations

import numpy as np

from tddp.core.evaluation import Criterion
from tddp.core.task import Problem
from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.references import ReferenceSearch
from tddp.plugins.planners.gd.step import (
    EXTRAPOLATION,
    AdaDelta,
    Point,
    _point,
    criterion_rule,
    evaluate_candidates,
    step_sizes,
    unit,
)

#: AdaDelta steps are tried whole and times ``shrink``: one failed joint step would end
#: a criterion, and more lengths cost more than they gain (bench/plan.py).
ADADELTA_LENGTHS = 2


def candidate_directions(
    problem: Problem, point: Point, search: ReferenceSearch | None, count: int
) -> np.ndarray:
    """(1 + count, K): the evaluation gradient, then each rank's reference direction.

    Rank i's direction at stage n is Σ_p ∂F̃_{A,p}ᵀ 2W(x*_{o,i} − x̄_o) over the processes
    p that a_n feeds (as ``reference_directions``), all ranks in one product.
    """
    directions = np.zeros((1 + count, problem.dim))
    directions[0] = problem.join(point.gradient)[0]
    if not count:
        return directions
    graph = problem.graph
    for stage in problem.plan_stages:
        where = problem.slices[stage]
        for process in graph.consumers[stage]:
            output = process.output
            if process.index not in point.jacobians or output not in search.points:
                continue
            jacobian = point.jacobians[process.index][:, process.action_slices[stage]]
            ranks = np.minimum(np.arange(count), search.count - 1)
            errors = search.points[output].states[ranks] - point.means[output]  # (count, D)
            directions[1:, where] += errors @ (2.0 * search.weight_matrix(output)).T @ jacobian
    return directions


def unit_steps(problem: Problem, gradients: np.ndarray) -> np.ndarray:
    """(2C, K): each of the C range-scaled gradients scaled per stage, then jointly."""
    starts = [problem.slices[s].start for s in problem.plan_stages]
    lengths = [problem.slices[s].stop - problem.slices[s].start for s in problem.plan_stages]
    norms = np.sqrt(np.add.reduceat(gradients**2, starts, axis=1))  # (C, stages)
    per_coordinate = np.repeat(norms, lengths, axis=1)  # (C, K)
    largest = norms.max(axis=1, keepdims=True)
    return np.concatenate([unit(gradients, per_coordinate), unit(gradients, largest)])


def joint_step_gd(
    problem: Problem,
    criterion: Criterion,
    point: Point,
    options: GradientConfig,
    search: ReferenceSearch | None = None,
    adadelta: AdaDelta | None = None,
    scales: dict[str, float] | None = None,
    rule: str | None = None,
    extrapolate: np.ndarray | None = None,
):
    """One joint sweep; the arguments and result are those of ``step_gd``.

    ``scales`` holds one value per stage as for the sequential sweep; here they are
    kept equal (the step of the whole plan).
    """
    if problem.dim == 0:  # nothing to move
        return point, 0
    side = np.diff(problem.bounds, axis=1)[:, 0]
    rule = rule or criterion_rule(options, last=True)
    count = options.reference_candidates if search is not None else 0
    gradients = candidate_directions(problem, point, search, count) * side  # (C, K)
    if adadelta is not None:
        # Where one stage's AdaDelta step fails, a sequential sweep still moves the
        # others; a joint step fails as a whole, so it also comes shortened.
        sizes = options.shrink ** np.arange(ADADELTA_LENGTHS)
        steps = (sizes[:, None, None] * adadelta.steps(slice(None), gradients)[None]).reshape(
            -1, problem.dim
        )
    else:
        if rule == "fixed":
            sizes = np.array([options.step])
        else:
            sizes = step_sizes(options, max(scales.values()) if scales else None)
        units = unit_steps(problem, gradients)
        steps = (sizes[:, None, None] * units[None]).reshape(-1, problem.dim)
    candidates = point.actions[None, :] + steps * side
    if extrapolate is not None:
        factors = np.asarray(EXTRAPOLATION)[:, None]
        candidates = np.concatenate([candidates, point.actions + factors * extrapolate])
    candidates = problem.clip(candidates)
    result = evaluate_candidates(problem, candidates, criterion)
    best = int(np.argmax(result.value))
    improved = result.value[best] > point.value
    if scales is not None and rule == "linesearch":
        per_size = len(steps) // len(sizes)
        if not improved:
            scales.update(dict.fromkeys(scales, sizes[-1] * options.shrink))
        elif best < len(steps):  # a step along a direction, not a pattern move
            scales.update(dict.fromkeys(scales, sizes[best // per_size]))
    if improved:
        if adadelta is not None and best < len(steps):
            adadelta.commit(slice(None), gradients[best % len(gradients)], steps[best])
        point = _point(candidates, result, best)
    return point, len(candidates)
