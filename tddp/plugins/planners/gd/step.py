"""StepGD (Alg. 1): one backward sweep over the action stages, every candidate batched.

For each action stage (reverse topological order) the candidate directions are ∂J/∂a_n
of the current criterion (Eq. 9) and, per best reference i, ∂F̃_{A}ᵀ 2W(x*_i − x̄) summed
over the processes a_n feeds (Sec. II-D); every candidate (and every step size of the
line search) is evaluated in one batched forward pass and the best is kept if it
improves the criterion. J is the criterion evaluated from the plan's start stage, which
for choosing ``a_n`` is equivalent to J_n (rewards before n do not depend on a_n) and
also holds on branches and merges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tddp.core.evaluation import BatchEvaluation, Criterion, Rollout, evaluate
from tddp.core.task import Problem
from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.references import ReferenceSearch
from tddp.plugins.planners.gd.value_functions import OneStepReferenceCriterion

#: The line search gives up below this step (fraction of the action range).
MIN_STEP = 1e-6
#: Multiples of the last two sweeps' displacement tried by the line search (extrapolate).
EXTRAPOLATION = (1.0, 2.0, 4.0)
#: Directions shorter than this (range-scaled) count as zero: they give no step.
ZERO = 1e-15


def step_sizes(options: GradientConfig, last: float | None = None) -> np.ndarray:
    """The line search's ``tries`` step sizes, each ``shrink`` times the one before.

    After an accepted step ``last`` they start at ``last / shrink`` (at most 1, the
    whole action range), so that the search can grow the step again; without one, at
    ``initial_step``. Both sweeps, sequential and joint, use this schedule.
    """
    first = options.initial_step if last is None else min(last / options.shrink, 1.0)
    return first * options.shrink ** np.arange(options.tries)


def unit(vectors: np.ndarray, norms: np.ndarray) -> np.ndarray:
    """``vectors / norms`` (broadcast), 0 where a norm is not above ``ZERO``."""
    return np.where(norms > ZERO, vectors / np.where(norms > ZERO, norms, 1), 0.0)


@dataclass
class Point:
    """One action sequence with what the next StepGD stage needs from its evaluation."""

    actions: np.ndarray  # (K,)
    value: float
    gradient: dict[str, np.ndarray]  # stage -> (A,)
    means: dict[str, np.ndarray]  # stage -> (D,)
    jacobians: dict[int, np.ndarray]  # process -> (D_out, D_in)
    rollout: Rollout  # batch of one: lets another criterion score it without a forward pass


def _rollout_row(rollout: Rollout, i: int) -> Rollout:
    def take(array):
        return array if array.shape[0] == 1 else array[i : i + 1]

    return Rollout(
        rollout.start,
        {s: take(m) for s, m in rollout.means.items()},
        {s: take(c) for s, c in rollout.covs.items()},
        {s: take(a) for s, a in rollout.actions.items()},
        {p: take(j) for p, j in rollout.jacobians.items()},
        list(rollout.processes),
        list(rollout.stages),
    )


def _point(candidates: np.ndarray, result: BatchEvaluation, i: int) -> Point:
    rollout = result.rollout

    def row(array):
        return array[i] if array.shape[0] > 1 else array[0]

    return Point(
        actions=candidates[i].copy(),
        value=float(result.value[i]),
        gradient={s: row(g) for s, g in (result.gradient or {}).items()},
        means={s: row(m) for s, m in rollout.means.items()},
        jacobians={p: row(j) for p, j in rollout.jacobians.items()},
        rollout=_rollout_row(rollout, i),
    )


def _own_gradient(
    problem: Problem, criterion: Criterion, result: BatchEvaluation
) -> BatchEvaluation:
    # The one-step reference criterion replaces the chained ∂J/∂a of the core's pass.
    if result.gradient is not None and isinstance(criterion, OneStepReferenceCriterion):
        result.gradient = criterion.direct_gradient(problem.graph, result.rollout)
    return result


def evaluate_candidates(
    problem: Problem, candidates: np.ndarray, criterion: Criterion, gradient: bool = True
) -> BatchEvaluation:
    """J of ``candidates`` (B, K) under ``criterion`` with the gradient that criterion uses."""
    return _own_gradient(problem, criterion, problem.evaluate(candidates, criterion, gradient))


def evaluate_point(problem: Problem, actions: np.ndarray, criterion: Criterion) -> Point:
    candidates = np.asarray(actions, float).reshape(1, problem.dim)
    return _point(candidates, evaluate_candidates(problem, candidates, criterion), 0)


def rescore(problem: Problem, point: Point, criterion: Criterion, gradient: bool = True) -> Point:
    """``point`` under another criterion, from its stored rollout (no model queries)."""
    result = evaluate(problem.graph, point.rollout, criterion, gradient)
    return _point(point.actions[None], _own_gradient(problem, criterion, result), 0)


@dataclass
class AdaDelta:
    """Per-coordinate AdaDelta accumulators in range-scaled action units."""

    rho: float
    epsilon: float
    square_gradient: np.ndarray
    square_step: np.ndarray

    @classmethod
    def start(cls, dim: int, rho: float, epsilon: float) -> AdaDelta:
        return cls(rho, epsilon, np.zeros(dim), np.zeros(dim))

    def steps(self, where: slice, gradients: np.ndarray) -> np.ndarray:
        """Ascent steps (C, A) for candidate gradients (C, A), without committing."""
        square = self.rho * self.square_gradient[where] + (1 - self.rho) * gradients**2
        return (
            np.sqrt(self.square_step[where] + self.epsilon)
            / np.sqrt(square + self.epsilon)
            * gradients
        )

    def commit(self, where: slice, gradient: np.ndarray, step: np.ndarray) -> None:
        self.square_gradient[where] = (
            self.rho * self.square_gradient[where] + (1 - self.rho) * gradient**2
        )
        self.square_step[where] = self.rho * self.square_step[where] + (1 - self.rho) * step**2


def reference_directions(
    problem: Problem, point: Point, stage: str, search: ReferenceSearch, count: int
) -> np.ndarray:
    """Σ_p ∂F̃_{A,p}ᵀ 2W(x*_{o,i} − x̄_o) for the ``count`` best references i (count, A)."""
    graph = problem.graph
    directions = np.zeros((count, graph.stages[stage].action_dim))
    for process in graph.consumers[stage]:
        output = process.output
        if process.index not in point.jacobians or output not in search.points:
            continue
        jacobian = point.jacobians[process.index][:, process.action_slices[stage]]
        weight = search.weight_matrix(output)
        for rank in range(count):
            error = search.best(output, rank) - point.means[output]
            directions[rank] += jacobian.T @ (2.0 * weight @ error)
    return directions


def criterion_rule(options: GradientConfig, last: bool) -> str:
    """The step rule of one criterion: ``hybrid`` is AdaDelta for all but the last one,
    which is fine-tuned with the line search."""
    if options.step_rule == "hybrid":
        return "linesearch" if last else "adadelta"
    return options.step_rule


def step_gd(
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
    """Alg. 1: one backward sweep over the action stages. Returns (Point, evaluations).

    ``rule`` is ``linesearch``, ``fixed`` or ``adadelta`` (then ``adadelta`` holds the
    accumulators); by default the rule of the last criterion of ``options``. With the
    line search, ``scales`` (stage -> last accepted step) is updated in place: the next
    sweep tries that step ×1/shrink, ×1, ×shrink, ... (``tries`` sizes).
    ``extrapolate`` (K,) is a displacement of every action: the first stage's batch also
    holds ``point + f·extrapolate`` for f in EXTRAPOLATION (a pattern move).
    """
    side = np.diff(problem.bounds, axis=1)[:, 0]
    rule = rule or criterion_rule(options, last=True)
    if rule == "fixed":
        sizes = np.array([options.step])
    elif rule == "linesearch":
        sizes = step_sizes(options)
    else:
        sizes = np.array([1.0])
    ref_count = options.reference_candidates if search is not None else 0
    evaluations = 0
    for stage in reversed(problem.plan_stages):
        where = problem.slices[stage]
        if rule == "linesearch" and scales is not None:
            sizes = step_sizes(options, scales.get(stage, options.initial_step))
        directions = [point.gradient[stage][None, :]]
        if ref_count:
            directions.append(reference_directions(problem, point, stage, search, ref_count))
        gradients = np.concatenate(directions, axis=0) * side[where]  # range-scaled (C, A)
        if adadelta is not None:
            scaled_steps = adadelta.steps(where, gradients)
        else:
            scaled_steps = unit(gradients, np.linalg.norm(gradients, axis=1, keepdims=True))
            scaled_steps = (sizes[:, None, None] * scaled_steps[None]).reshape(
                -1, gradients.shape[1]
            )
        candidates = np.repeat(point.actions[None, :], len(scaled_steps), axis=0)
        candidates[:, where] += scaled_steps * side[where]
        if extrapolate is not None:
            factors = np.asarray(EXTRAPOLATION)[:, None]
            candidates = np.concatenate([candidates, point.actions + factors * extrapolate])
            extrapolate = None
        candidates = problem.clip(candidates)
        result = evaluate_candidates(problem, candidates, criterion)
        evaluations += len(candidates)
        best = int(np.argmax(result.value))
        improved = result.value[best] > point.value
        if scales is not None and rule == "linesearch":
            if not improved:
                scales[stage] = sizes[-1] * options.shrink
            elif best < len(scaled_steps):  # a step along a direction, not a pattern move
                scales[stage] = sizes[best // len(gradients)]
        if improved:
            if adadelta is not None:
                adadelta.commit(where, gradients[best], scaled_steps[best])
            point = _point(candidates, result, best)
    return point, evaluations
