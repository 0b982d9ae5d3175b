"""Choosing a stage's actions: the paper's complete action selection (Sec. II-G).

Reference search, PlanGD, exploration noise. (In the rest of tddp a *selection* is a
skill choice, ``select:``; this module only chooses continuous actions.)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.task import Problem
from tddp.plugins.planners.batches import scores
from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.plan import initial_guess, make_criteria, plan_gd
from tddp.plugins.planners.gd.references import (
    ReferenceSearch,
    database_samples,
    step_gd_ref,
)


def update_references(
    problem: Problem,
    search: ReferenceSearch,
    options: GradientConfig,
    database,
    rng: np.random.Generator,
    probe: np.ndarray,
) -> None:
    """Sec. II-G first half: replace search points, then StepGDRef ``reference_rounds``×.

    ``probe`` (M, K) are action samples whose predicted means widen the stages' boxes.
    """
    stages = [problem.stage, *problem.stages]
    samples, observed = database_samples(
        database, problem.graph, stages, keep=options.database_points, min_reward=None
    )
    _, means = scores(problem, probe, means=True)
    for name in problem.stages:
        predicted = means[name]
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
    problem: Problem,
    actions: np.ndarray,
    variance: float,
    options: GradientConfig,
    rng: np.random.Generator,
):
    """Sec. II-G: zero-mean Gaussian noise, std = min(c·√Σvar[R_n], cap) × action range."""
    scale = min(options.noise_coefficient * np.sqrt(max(variance, 0.0)), options.noise_cap)
    side = np.diff(problem.bounds, axis=1)[:, 0]
    noise = rng.normal(0.0, 1.0, problem.dim) * scale * side
    return problem.clip(actions + noise), scale


def choose_actions(
    problem: Problem,
    options: GradientConfig,
    rng: np.random.Generator,
    search: ReferenceSearch | None = None,
    database=None,
):
    """The complete action selection.

    Returns:
        ``(actions (K,), J, iterations, info)``: the chosen actions (with exploration
        noise when ``options.noise``), their J under the task's criterion, the StepGD
        sweeps run, and a dict of what the plan went through (criteria, evaluations,
        per-criterion history, initial guess, noise).
    """
    names = options.active_criteria
    probe = problem.random(rng, max(options.init_samples, 1))
    # Scored by the evaluation, the guess's random fill is drawn before the reference
    # search uses ``rng``, so every ablation with the same seed and database scores the
    # same pool; ``first`` keeps the authors' order (the fill after the search).
    same_pool = options.init_scoring == "evaluation"
    pool_rng = np.random.default_rng(rng.integers(2**63)) if same_pool else rng
    if options.references:
        if search is None:
            raise TddpError("references are on but no ReferenceSearch was given")
        update_references(problem, search, options, database, rng, probe)
    else:
        search = None
    criteria = make_criteria(problem, names, search, options.reference)
    scoring = problem.criterion if same_pool else criteria[0][1]
    initial, guess_info = initial_guess(
        problem,
        scoring,
        pool_rng,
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
