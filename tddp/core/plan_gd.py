"""StepGD, PlanGD, the initial guess and the complete action selection (Sec. II-E, II-G).

Generic over any graph: every J below is the criterion evaluated from the plan's start
stage, which for choosing ``a_n`` is equivalent to J_n (rewards before n do not depend
on a_n) and also holds on branches and merges.

* :func:`step_gd` (Alg. 1): the action stages backwards (reverse topological order);
  for each, the candidate directions are ∂J/∂a_n of the current criterion (Eq. 9) and,
  per best reference i, ∂F̃_{A}ᵀ 2W(x*_i − x̄) summed over the processes a_n feeds
  (Sec. II-D); every candidate (and every step size of the line search) is evaluated in
  one batched forward pass and the best is kept if it improves the criterion.
* :func:`plan_gd` (Alg. 2): a sequence of criteria, StepGD repeated until no
  improvement or an iteration cap, the best plan under the evaluation criterion kept
  across criteria, Gaussian restart noise between equal criteria (line C). With the
  default ``hybrid`` step rule every criterion but the last takes AdaDelta steps and
  the last fine-tunes the best plan with the line search, whose sweeps also try a
  pattern move along the last two sweeps' displacement. A criterion that starts from
  the best plan re-scores that plan's stored rollout instead of querying the models.
* :func:`initial_guess`: past action sequences from the database plus random samples,
  scored by the first criterion.
* :func:`select_actions` (Sec. II-G): reference search, PlanGD, exploration noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.evaluation import BatchEvaluation, Criterion, ExpectedReward, Rollout, evaluate
from tddp.core.references import ReferenceSearch, database_samples, step_gd_ref

CRITERIA = ("ref", "sum", "ucb", "evaluation")
STEP_RULES = ("hybrid", "linesearch", "fixed", "adadelta")
#: The line search gives up below this step (fraction of the action range).
MIN_STEP = 1e-6
#: Multiples of the last two sweeps' displacement tried by the line search (extrapolate).
EXTRAPOLATION = (1.0, 2.0, 4.0)


@dataclass(frozen=True)
class PlanGDOptions:
    """Every switch of the gradient planner; the ``gd`` plugin's options mirror these."""

    criteria: tuple[str, ...] = ("ref", "ref", "evaluation", "evaluation", "evaluation")
    references: bool = True
    reference_candidates: int = 2
    points: int = 6
    database_points: int = 3
    random_points: int = 1
    reference_rounds: int = 3
    reference_weight: float = 1.0
    reference_step: float = 0.05
    database_init: bool = True
    init_episodes: int = 10
    init_min_reward: float | None = None
    init_samples: int = 20
    step_rule: str = "hybrid"
    step: float = 0.03
    initial_step: float = 0.2
    shrink: float = 0.5
    tries: int = 4
    extrapolate: bool = True
    adadelta_rho: float = 0.95
    adadelta_epsilon: float = 1e-3
    max_iterations: int = 40
    tolerance: float = 1e-5
    restart_noise: float = 0.2
    noise: bool = False
    noise_coefficient: float = 0.005
    noise_cap: float = 1.0

    def __post_init__(self):
        unknown = [c for c in self.criteria if c not in CRITERIA]
        if unknown:
            raise TddpError(f"unknown criteria {unknown}; expected entries of {list(CRITERIA)}")
        if not self.criteria or self.criteria[-1] == "ref":
            raise TddpError(
                "the criteria list must end with an evaluation criterion "
                "('evaluation', 'sum' or 'ucb'), not 'ref'"
            )
        if self.step_rule not in STEP_RULES:
            raise TddpError(
                f"unknown step_rule {self.step_rule!r}; expected one of {list(STEP_RULES)}"
            )

    @property
    def active_criteria(self) -> tuple[str, ...]:
        """The criteria actually run: ``ref`` entries are dropped without references."""
        return tuple(c for c in self.criteria if self.references or c != "ref")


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


def evaluate_point(problem, actions: np.ndarray, criterion: Criterion) -> Point:
    candidates = np.asarray(actions, float).reshape(1, problem.dim)
    return _point(candidates, problem.evaluate(candidates, criterion), 0)


def rescore(problem, point: Point, criterion: Criterion, gradient: bool = True) -> Point:
    """``point`` under another criterion, from its stored rollout (no model queries)."""
    result = evaluate(problem.graph, point.rollout, criterion, gradient)
    return _point(point.actions[None], result, 0)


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
    problem, point: Point, stage: str, search: ReferenceSearch, count: int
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


def criterion_rule(options: PlanGDOptions, last: bool) -> str:
    """The step rule of one criterion: ``hybrid`` is AdaDelta for all but the last one,
    which is fine-tuned with the line search."""
    if options.step_rule == "hybrid":
        return "linesearch" if last else "adadelta"
    return options.step_rule


def step_gd(
    problem,
    criterion: Criterion,
    point: Point,
    options: PlanGDOptions,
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
        sizes = options.initial_step * options.shrink ** np.arange(options.tries)
    else:
        sizes = np.array([1.0])
    ref_count = options.reference_candidates if search is not None else 0
    evaluations = 0
    for stage in reversed(problem.plan_stages):
        where = problem.slices[stage]
        if rule == "linesearch" and scales is not None:
            first = min(scales.get(stage, options.initial_step) / options.shrink, 1.0)
            sizes = first * options.shrink ** np.arange(options.tries)
        directions = [point.gradient[stage][None, :]]
        if ref_count:
            directions.append(reference_directions(problem, point, stage, search, ref_count))
        gradients = np.concatenate(directions, axis=0) * side[where]  # range-scaled (C, A)
        if adadelta is not None:
            scaled_steps = adadelta.steps(where, gradients)
        else:
            norm = np.linalg.norm(gradients, axis=1, keepdims=True)
            scaled_steps = np.where(norm > 1e-15, gradients / np.where(norm > 1e-15, norm, 1), 0.0)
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
        result = problem.evaluate(candidates, criterion)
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


@dataclass
class PlanGDResult:
    actions: np.ndarray
    value: float  # J under the evaluation criterion
    iterations: int
    evaluations: int
    history: list[dict[str, Any]] = field(default_factory=list)


def plan_gd(
    problem,
    criteria: list[tuple[str, Criterion]],
    initial: np.ndarray,
    options: PlanGDOptions,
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
            new, count = step_gd(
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
                if rule == "linesearch" and max(scales.values()) > MIN_STEP:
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


def database_actions(
    problem, database, episodes: int = 10, min_reward: float | None = None
) -> np.ndarray:
    """Past action sequences from the plan's stage on (M, K), clipped to the bounds."""
    if database is None or problem.dim == 0:
        return np.zeros((0, problem.dim))
    rows = []
    for row in database.best_episodes(episodes, min_reward=min_reward):
        taken = database.actions_from(row.id, list(problem.plan_stages))
        if any(s not in taken or taken[s] is None for s in problem.plan_stages):
            continue
        try:
            rows.append(problem.join({s: np.asarray(taken[s], float) for s in taken})[0])
        except ValueError:
            continue  # recorded under a different action shape
    if not rows:
        return np.zeros((0, problem.dim))
    return problem.clip(np.array(rows))


def initial_guess(
    problem,
    criterion: Criterion,
    rng: np.random.Generator,
    database=None,
    episodes: int = 10,
    min_reward: float | None = None,
    samples: int = 20,
    extra: np.ndarray | None = None,
):
    """The best of database action sequences and random samples under ``criterion``.

    Random samples fill up to ``samples`` candidates (at least one). Returns
    (actions (K,), how many candidates came from the database).
    """
    from_db = database_actions(problem, database, episodes, min_reward)
    parts = [from_db]
    if extra is not None:
        parts.append(extra)
    have = sum(len(p) for p in parts)
    parts.append(problem.random(rng, max(samples - have, 1)))
    candidates = np.concatenate(parts, axis=0)
    values = problem.evaluate(candidates, criterion, gradient=False).value
    best = int(np.argmax(values))
    return candidates[best].copy(), {
        "database_candidates": len(from_db),
        "from_database": bool(best < len(from_db)),
    }


def make_criteria(problem, names: tuple[str, ...], search: ReferenceSearch | None):
    """[(name, Criterion)] for the names of a criteria list."""
    out = []
    task_criterion = problem.criterion
    f_ucb = getattr(task_criterion, "f_ucb", 1.0)
    reference = None
    for name in names:
        if name == "ref":
            if reference is None:
                reference = search.criterion(list(problem.graph.descendants(problem.stage)))
            out.append((name, reference))
        elif name == "evaluation":
            out.append((name, task_criterion))
        elif name == getattr(task_criterion, "name", None):
            out.append((name, task_criterion))
        else:
            out.append((name, ExpectedReward(name, f_ucb)))
    return out


def update_references(
    problem,
    search: ReferenceSearch,
    options: PlanGDOptions,
    database,
    rng: np.random.Generator,
    probe: np.ndarray,
) -> None:
    """Sec. II-G first half: replace search points, then StepGDRef ``reference_rounds``×.

    ``probe`` (M, K) are action samples whose predicted means widen the stages' boxes.
    """
    stages = [problem.stage, *problem.graph.descendants(problem.stage)]
    samples, observed = database_samples(
        database, problem.graph, stages, keep=options.database_points, min_reward=None
    )
    rollout = problem.evaluate(probe, gradient=False).rollout
    for name in problem.graph.descendants(problem.stage):
        predicted = rollout.means[name]
        if name in observed:
            predicted = np.concatenate([observed[name], predicted], axis=0)
        observed[name] = predicted
    for name, (mean, _) in problem.belief.items():
        observed[name] = np.concatenate(
            [observed.get(name, np.zeros((0, len(mean)))), np.asarray(mean, float).reshape(1, -1)],
            axis=0,
        )
    search.grow_boxes({s: v for s, v in observed.items() if s in problem.graph.stages})
    pinned = {
        s: np.asarray(m, float).reshape(-1) for s, (m, _) in problem.belief.items() if s in stages
    }
    search.prepare(stages, pinned, rng)
    search.rank()
    search.replace(samples, rng, options.database_points, options.random_points)
    for _ in range(options.reference_rounds):
        step_gd_ref(search)


def exploration_noise(
    problem, actions: np.ndarray, variance: float, options: PlanGDOptions, rng: np.random.Generator
):
    """Sec. II-G: zero-mean Gaussian noise, std = min(c·√Σvar[R_n], cap) × action range."""
    scale = min(options.noise_coefficient * np.sqrt(max(variance, 0.0)), options.noise_cap)
    side = np.diff(problem.bounds, axis=1)[:, 0]
    noise = rng.normal(0.0, 1.0, problem.dim) * scale * side
    return problem.clip(actions + noise), scale


def select_actions(
    problem,
    options: PlanGDOptions,
    rng: np.random.Generator,
    search: ReferenceSearch | None = None,
    database=None,
):
    """The complete action selection. Returns (actions (K,), J, info dict)."""
    names = options.active_criteria
    probe = problem.random(rng, max(options.init_samples, 1))
    if options.references:
        if search is None:
            raise TddpError("references are on but no ReferenceSearch was given")
        update_references(problem, search, options, database, rng, probe)
    else:
        search = None
    criteria = make_criteria(problem, names, search)
    initial, guess_info = initial_guess(
        problem,
        criteria[0][1],
        rng,
        database if options.database_init else None,
        options.init_episodes,
        options.init_min_reward,
        options.init_samples,
        extra=probe,
    )
    result = plan_gd(problem, criteria, initial, options, rng, search)
    actions, value = result.actions, result.value
    info: dict[str, Any] = {
        "criteria": list(names),
        "evaluations": result.evaluations,
        "history": result.history,
        **guess_info,
    }
    if options.noise:
        final = problem.evaluate(actions[None], gradient=False)
        variance = float(sum(v[0] for v in final.variance.values()))
        noisy, scale = exploration_noise(problem, actions, variance, options, rng)
        info.update(
            noise_scale=scale,
            noise=(noisy - actions).tolist(),
            planned=actions.tolist(),
            planned_value=value,
        )
        actions = noisy
        value = float(problem.evaluate(actions[None], gradient=False).value[0])
    return actions, value, result.iterations, info
