"""Reference states: the ref criterion (Eq. 11), the objective of Eq. 12–14, StepGDRef."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import branch_merge_task, chain_task

import tddp
from tddp.plugins.planners.gd.references import (
    OneStepReferenceCriterion,
    ReferenceCriterion,
    ReferenceSearch,
    step_gd_ref,
)


def _nonlinear_chain():
    """x1 = sin(x0 + a0), x2 = x1² + a1 (a bounded 2-stage chain with a merge-free path)."""

    def first(x, a):
        return np.sin(x + a)

    def second(x, a):
        return np.concatenate([x**2 + a, x[:, :1] * a[:, 1:]], axis=1)

    return tddp.load_task(
        {
            "name": "nonlinear",
            "stages": {
                "s0": {
                    "state": {"p": [-1, 1], "q": [-1, 1]},
                    "action": {"u": [-1, 1], "v": [-1, 1]},
                },
                "s1": {
                    "state": {"p": None, "q": None},
                    "action": {"w": [-1, 1], "z": [-1, 1]},
                    "reward": {"plugin": "quadratic", "target": {"p": 0.2}},
                },
                "s2": {
                    "state": {"p": None, "q": None, "r": None},
                    "reward": {"plugin": "function", "f": lambda x: -np.sum((x - 0.3) ** 4, 1)},
                },
            },
            "processes": [
                {"from": ["s0"], "to": "s1", "model": {"plugin": "function", "f": first}},
                {"from": ["s1"], "to": "s2", "model": {"plugin": "function", "f": second}},
            ],
        }
    )


def _central(function, x, h=1e-6):
    grad = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        grad.flat[i] = (function(x + e) - function(x - e)) / (2 * h)
    return grad


def test_ref_criterion_value_is_eq11_under_a_belief():
    rng = np.random.default_rng(0)
    task = tddp.load_task(chain_task(seed=1, n_stages=3))
    stage = task.graph.stages["s1"]
    target, root = rng.normal(size=stage.dim), rng.normal(size=(stage.dim, stage.dim))
    weight = root @ root.T
    mean = rng.normal(size=(4, stage.dim))
    cov = np.stack([r @ r.T for r in rng.normal(size=(4, stage.dim, stage.dim))])
    value, grad, _, _ = ReferenceCriterion({"s1": target}, {"s1": weight}).terms(stage, mean, cov)
    error = target - mean
    expected = -np.einsum("bi,ij,bj->b", error, weight, error) - np.trace(
        weight @ cov, axis1=1, axis2=2
    )
    np.testing.assert_allclose(value, expected)
    np.testing.assert_allclose(grad, 2 * error @ weight)
    # Monte Carlo of E[V] for one belief.
    draws = rng.multivariate_normal(mean[0], cov[0], size=200_000)
    sample = -np.einsum("bi,ij,bj->b", target - draws, weight, target - draws).mean()
    assert value[0] == pytest.approx(sample, rel=2e-2)


@pytest.mark.parametrize("build", [chain_task, branch_merge_task])
def test_ref_criterion_gradient_through_the_graph_matches_central_differences(build):
    task = tddp.load_task(build(seed=2))
    start = task.stages[0]
    problem = task.problem(start, task.belief(start, np.full(task.graph.stages[start].dim, 0.1)))
    rng = np.random.default_rng(3)
    below = task.graph.descendants(start)
    criterion = ReferenceCriterion(
        {s: rng.normal(size=task.graph.stages[s].dim) for s in below},
        {s: np.eye(task.graph.stages[s].dim) * 0.7 for s in below},
    )
    actions = problem.random(rng, 1)[0]
    result = problem.evaluate(actions[None], criterion)
    numeric = _central(lambda a: problem.evaluate(a[None], criterion, False).value[0], actions)
    np.testing.assert_allclose(problem.flat_gradient(result)[0], numeric, rtol=1e-5, atol=1e-6)


def _search(task, stages, seed=0):
    search = ReferenceSearch(task.graph, points=6)
    rng = np.random.default_rng(seed)
    search.grow_boxes({s: rng.normal(size=(20, task.graph.stages[s].dim)) for s in stages})
    search.prepare(stages, {}, rng)
    return search, rng


@pytest.mark.parametrize("which", ["nonlinear", "merge"])
def test_reference_objective_gradients_eq13_eq14(which):
    task = _nonlinear_chain() if which == "nonlinear" else tddp.load_task(branch_merge_task(1))
    stages = task.stages
    search, rng = _search(task, stages)
    for name in stages:
        refs = search.points[name]
        states, actions = refs.states.copy(), refs.actions.copy()
        _, grad_x, grad_a = search.objective(name, states, actions, gradient=True)
        for i in range(2):
            nx = _central(
                lambda x, i=i, n=name, a=actions: search.objective(n, x[None], a[i : i + 1])[0],
                states[i],
            )
            np.testing.assert_allclose(grad_x[i], nx, rtol=1e-4, atol=1e-6)
            if actions.shape[1]:
                na = _central(
                    lambda a, i=i, n=name, x=states: search.objective(n, x[i : i + 1], a[None])[0],
                    actions[i],
                )
                np.testing.assert_allclose(grad_a[i], na, rtol=1e-4, atol=1e-6)


def test_step_gd_ref_improves_every_point_and_keeps_the_best_first():
    task = _nonlinear_chain()
    search, _ = _search(task, task.stages, seed=4)
    search.rank()
    before = {s: search.points[s].scores.copy() for s in task.stages}
    step_gd_ref(search)
    last = task.stages[-1]
    # The last stage has no consumers: its scores are R only and may only improve.
    assert np.all(np.sort(search.points[last].scores) >= np.sort(before[last]) - 1e-12)
    assert search.points[last].scores.max() > before[last].max()
    for name in task.stages:
        scores = search.points[name].scores
        assert np.all(np.diff(scores) <= 0), "points must be sorted best first"
    for _ in range(60):
        step_gd_ref(search)
    # The terminal reference climbs to the maximiser of -Σ(x - 0.3)^4.
    np.testing.assert_allclose(search.best(last), 0.3, atol=0.05)


def test_replace_puts_database_samples_before_random_ones_and_pins_known_states():
    task = _nonlinear_chain()
    search, rng = _search(task, task.stages)
    search.prepare(task.stages, {"s0": np.array([0.5, -0.5])}, rng)
    sample = (np.array([0.11, 0.22]), np.array([0.3, -0.3]))
    old = search.points["s1"].states.copy()
    search.replace({"s1": [sample]}, rng, database_points=3, random_points=1)
    refs = search.points["s1"]
    np.testing.assert_allclose(refs.states[4], sample[0])
    np.testing.assert_allclose(refs.actions[4], sample[1])
    assert not np.allclose(refs.states[5], old[5])
    np.testing.assert_allclose(refs.states[:4], old[:4])
    np.testing.assert_allclose(search.points["s0"].states, [[0.5, -0.5]] * 6)
    step_gd_ref(search)
    np.testing.assert_allclose(search.points["s0"].states, [[0.5, -0.5]] * 6)


def test_weight_matrix_normalises_by_the_box():
    task = _nonlinear_chain()
    search = ReferenceSearch(task.graph, weight=2.0)
    search.grow_boxes({"s1": np.array([[0.0, 0.0], [1.0, 4.0]])})
    side = np.array([1.1, 4.4])
    np.testing.assert_allclose(search.weight_matrix("s1"), np.diag(2.0 / side**2))
    # Declared bounds win over observations.
    search.grow_boxes({"s0": np.array([[0.0, 0.0], [5.0, 5.0]])})
    np.testing.assert_allclose(search.box("s0"), [[-1, 1], [-1, 1]])


def _one_step_case(which):
    if which == "nonlinear":
        return _nonlinear_chain()
    if which == "linear":
        return tddp.load_task(chain_task(seed=3, n_stages=5, action_every=1))
    return tddp.load_task(branch_merge_task(seed=2))


@pytest.mark.parametrize("which", ["nonlinear", "linear", "merge"])
def test_one_step_ref_gradient_is_each_actions_own_process_only(which):
    """∂/∂a_n of the one-step form = ∂/∂a_n of E[V] at the stages a_n feeds directly,
    by central differences; nothing chained from later stages or into earlier actions."""
    task = _one_step_case(which)
    start = task.stages[0]
    problem = task.problem(start, task.belief(start, np.full(task.graph.stages[start].dim, 0.1)))
    rng = np.random.default_rng(5)
    below = task.graph.descendants(start)
    targets = {s: rng.normal(size=task.graph.stages[s].dim) for s in below}
    weights = {s: np.eye(task.graph.stages[s].dim) * 0.7 for s in below}
    one_step = OneStepReferenceCriterion(targets, weights, task.graph, list(problem.plan_stages))
    fed = {p.output for p in task.graph.processes if p.action_slices}
    assert set(one_step.targets) == fed & set(below)
    actions = problem.random(rng, 1)[0]
    result = problem.evaluate(actions[None], one_step)
    direct = one_step.direct_gradient(task.graph, result.rollout)
    chained = problem.flat_gradient(result)[0]
    for stage in problem.plan_stages:
        outputs = {p.output for p in task.graph.consumers[stage] if stage in p.action_slices}
        own = ReferenceCriterion({s: targets[s] for s in outputs}, {s: weights[s] for s in outputs})
        numeric = _central(lambda a, c=own: problem.evaluate(a[None], c, False).value[0], actions)
        where = problem.slices[stage]
        np.testing.assert_allclose(direct[stage][0], numeric[where], rtol=1e-5, atol=1e-6)
    # On these graphs a later stage's term reaches earlier actions, so the forms differ.
    assert not np.allclose(problem.join(direct)[0], chained, atol=1e-6)


def test_reference_form_selects_the_criterion_and_rejects_unknown_forms():
    task = _nonlinear_chain()
    search, _ = _search(task, task.stages)
    assert type(search.criterion(["s1", "s2"])) is ReferenceCriterion
    one = search.criterion(["s1", "s2"], "one_step", ["s1"])
    assert isinstance(one, OneStepReferenceCriterion) and set(one.targets) == {"s2"}
    with pytest.raises(ValueError, match="one_step"):
        search.criterion(["s1"], "both")
