"""The ilqr planner: its quadratic, its box QP, optima on linear-Gaussian graphs, safety."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import branch_merge_task, chain_task
from scipy.optimize import minimize

import tddp
from tddp.core.evaluation import Criterion, ExpectedReward
from tddp.plugins.planners.ilqr_boxqp import box_qp
from tddp.plugins.planners.ilqr_expansion import gauss_newton

LEARN_TASK = Path(__file__).parents[1] / "data" / "learn-task.yaml"


def known_problem(spec, seed=0):
    task = tddp.load_task(spec)
    start = task.stages[0]
    dim = task.graph.stages[start].dim
    state = np.random.default_rng(seed).uniform(-1, 1, dim)
    return task, task.problem(start, {start: (state, np.zeros((dim, dim)))})


def widen_actions(spec, half_width):
    for stage in spec["stages"].values():
        for name in stage.get("action", {}):
            stage["action"][name] = [-half_width, half_width]
    return spec


def central_gradient(problem, flat, h=1e-5):
    out = np.zeros(problem.dim)
    for k in range(problem.dim):
        step = np.zeros(problem.dim)
        step[k] = h
        values = problem.evaluate(np.stack([flat + step, flat - step]), gradient=False).value
        out[k] = (values[0] - values[1]) / (2 * h)
    return out


def central_hessian(problem, flat, h=1e-4):
    """Central differences of the core's exact gradient (K, K)."""
    out = np.zeros((problem.dim, problem.dim))
    for k in range(problem.dim):
        step = np.zeros(problem.dim)
        step[k] = h
        grads = problem.flat_gradient(problem.evaluate(np.stack([flat + step, flat - step])))
        out[:, k] = (grads[0] - grads[1]) / (2 * h)
    return 0.5 * (out + out.T)


GRAPHS = {"chain": chain_task, "branch-merge": branch_merge_task}
EVALUATIONS = [{"kind": "sum"}, {"kind": "ucb", "f_ucb": 1.0}]


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=lambda e: e["kind"])
@pytest.mark.parametrize("graph", list(GRAPHS))
@pytest.mark.parametrize("seed", range(2))
def test_the_quadratic_is_exact_on_linear_gaussian_graphs(graph, seed, evaluation):
    # Linear models: covariances do not depend on the actions and J is the quadratic
    # (sum) or has the Hessian (ucb) the expansion gives; both checked numerically.
    task, problem = known_problem(GRAPHS[graph](seed, noise=1e-2, evaluation=evaluation), seed)
    flat = problem.random(np.random.default_rng(seed), 1)[0]
    quadratic = gauss_newton(problem, flat)
    assert np.allclose(quadratic.gradient, central_gradient(problem, flat), rtol=1e-6, atol=1e-8)
    assert np.allclose(quadratic.hessian, central_hessian(problem, flat), rtol=1e-5, atol=1e-7)
    assert quadratic.value == pytest.approx(problem.evaluate(flat[None]).value[0])


def closed_form_optimum(problem):
    """argmax of the quadratic J, −G⁺g from numerical derivatives of the core's J, and
    whether it is unique (G negative definite; else the least-norm point of a flat ridge)."""
    zero = np.zeros(problem.dim)
    hessian = central_hessian(problem, zero)
    gradient = problem.flat_gradient(problem.evaluate(zero[None]))[0]
    eigenvalues = np.linalg.eigvalsh(hessian)
    assert np.all(eigenvalues < 1e-9), "test task must be concave"
    optimum = np.linalg.lstsq(hessian, -gradient, rcond=1e-10)[0]
    return optimum, bool(np.all(eigenvalues < -1e-6))


@pytest.mark.parametrize("graph", list(GRAPHS))
@pytest.mark.parametrize("seed", range(3))
def test_linear_gaussian_graphs_reach_the_closed_form_optimum_in_two_iterations(graph, seed):
    spec = widen_actions(GRAPHS[graph](seed, noise=1e-2), 50.0)
    spec["planner"] = {"plugin": "ilqr"}
    task, problem = known_problem(spec, seed)
    optimum, unique = closed_form_optimum(problem)
    assert np.all(np.abs(optimum) < 50.0)  # inside the bounds
    stage = problem.stage
    plan = task.plan(stage, problem.belief[stage][0], seed=seed)
    assert plan.planner == "ilqr" and plan.iterations <= 2
    assert plan.info["stop"] == "converged"
    best = problem.evaluate(optimum[None], gradient=False).value[0]
    assert plan.value == pytest.approx(best, abs=1e-9)
    if unique:
        assert np.allclose(plan.vector, optimum, atol=1e-6)


def bounded_reference(problem):
    """L-BFGS-B on −J with the core's gradient, from several starts; the best optimum."""
    best = None
    for start in problem.random(np.random.default_rng(0), 5):
        result = minimize(
            lambda a: -problem.evaluate(a[None], gradient=False).value[0],
            start,
            jac=lambda a: -problem.flat_gradient(problem.evaluate(a[None]))[0],
            bounds=list(map(tuple, problem.bounds)),
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 2000},
        )
        if best is None or result.fun < best.fun:
            best = result
    return best.x, -best.fun


@pytest.mark.parametrize("graph", list(GRAPHS))
@pytest.mark.parametrize("seed", range(3))
def test_with_active_bounds_the_bounded_optimum_of_l_bfgs_b(graph, seed):
    spec = widen_actions(GRAPHS[graph](seed, noise=1e-2), 0.2)
    task, problem = known_problem(spec, seed)
    reference, value = bounded_reference(problem)
    on_bound = np.isclose(np.abs(reference), 0.2, atol=1e-9)
    assert on_bound.any(), "test task must have an active bound"
    planner = task.planner({"plugin": "ilqr"})
    plan = planner.plan(problem, None, np.random.default_rng(seed))
    assert plan.value >= value - 1e-9
    assert np.allclose(plan.vector, reference, atol=1e-5)
    assert np.all(np.abs(plan.vector) <= 0.2)


def smooth_f1(x, a):
    return np.stack([np.sin(x[:, 0] + a[:, 0]) + 0.5 * a[:, 1] ** 2, x[:, 1] * np.cos(a[:, 0])], 1)


def smooth_f2(x, a):
    return np.stack([np.tanh(x[:, 0] - x[:, 1] + a[:, 0]), x[:, 0] * x[:, 1] - a[:, 0] ** 3], 1)


def bumpy(x):
    return np.exp(-4 * (x[:, 0] - 0.3) ** 2) + 0.5 * np.exp(-10 * (x[:, 1] + 0.4) ** 2)


def nonlinear_task(noise):
    def block(f):
        return {"plugin": "function", "f": f, "noise": noise}

    return {
        "name": "nonlinear",
        "stages": {
            "root": {"state": {"p": [-1, 1], "q": [-1, 1]}, "action": {"u": [-1, 1], "v": [-1, 1]}},
            "mid": {
                "state": {"m0": None, "m1": None},
                "action": {"w": [-1, 1]},
                "reward": {"plugin": "quadratic", "target": {"m0": 0.4}, "weight": {"m0": 0.3}},
            },
            "end": {
                "state": {"e0": None, "e1": None},
                "reward": {"plugin": "function", "f": bumpy},
            },
        },
        "processes": [
            {"from": ["root"], "to": "mid", "model": block(smooth_f1)},
            {"from": ["mid"], "to": "end", "model": block(smooth_f2)},
        ],
        "evaluation": {"kind": "sum"},
        "planner": {"plugin": "ilqr", "init_samples": 1},
    }


@pytest.mark.parametrize("noise", [0.0, 0.05])
@pytest.mark.parametrize("seed", range(8))
def test_on_nonlinear_function_models_it_never_ends_below_its_start(seed, noise):
    task, problem = known_problem(nonlinear_task(noise), seed)
    planner = task.planner()
    plan = planner.plan(problem, None, np.random.default_rng(seed))
    assert plan.value >= plan.info["start"]
    # The reported J is that of the returned actions, which are within the bounds.
    again = problem.evaluate(plan.vector[None], gradient=False).value[0]
    assert plan.value == pytest.approx(again, rel=1e-12)
    assert np.all(plan.vector >= problem.bounds[:, 0]) and np.all(
        plan.vector <= problem.bounds[:, 1]
    )


def test_a_convex_reward_is_handled_by_raising_the_regularisation():
    # Maximising +x² makes −G negative: without μ growth the step has no minimiser.
    task = tddp.load_task(
        {
            "name": "convex",
            "stages": {
                "start": {"state": {"p": [-1, 1]}, "action": {"u": [-1, 1]}},
                "end": {
                    "state": {"p": None},
                    "reward": {"plugin": "function", "f": lambda x: x[:, 0] ** 2},
                },
            },
            "processes": [
                {
                    "from": ["start"],
                    "to": "end",
                    "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]},
                }
            ],
            "planner": {"plugin": "ilqr", "init_samples": 1},
        }
    )
    plan = task.plan("start", {"p": 0.1}, seed=3)
    assert plan.value >= plan.info["start"]
    assert abs(plan.vector[0]) == pytest.approx(1.0)  # the end of the box


def test_box_qp_matches_l_bfgs_b_and_reports_an_indefinite_matrix():
    rng = np.random.default_rng(5)
    for _ in range(20):
        root = rng.standard_normal((6, 6))
        matrix = root @ root.T + 0.1 * np.eye(6)
        linear = 3 * rng.standard_normal(6)
        lower, upper = -rng.uniform(0.1, 1, 6), rng.uniform(0.1, 1, 6)
        result = box_qp(matrix, linear, lower, upper)
        reference = minimize(
            lambda x, m=matrix, c=linear: 0.5 * x @ m @ x + c @ x,
            np.zeros(6),
            jac=lambda x, m=matrix, c=linear: m @ x + c,
            bounds=list(zip(lower, upper, strict=True)),
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12},
        )
        assert result.positive_definite
        assert np.allclose(result.x, reference.x, atol=1e-6)
    indefinite = box_qp(-np.eye(2), np.ones(2), -np.ones(2), np.ones(2))
    assert not indefinite.positive_definite
    with pytest.raises(ValueError, match="lower bound is above"):
        box_qp(np.eye(1), np.zeros(1), np.ones(1), -np.ones(1))


def test_options_are_validated_with_located_errors(tmp_path):
    spec = yaml.safe_load(LEARN_TASK.read_text())
    spec["planner"] = {"plugin": "ilqr", "regularisation_factor": 0.5}
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    with pytest.raises(tddp.ValidationError, match="planner.regularisation_factor"):
        tddp.load_task(path)


class Delegating(Criterion):
    """A criterion that is not an expected reward (its terms are the sum's)."""

    def terms(self, stage, mean, cov):
        return ExpectedReward("sum").terms(stage, mean, cov)


def test_ucb_tasks_plan_and_other_criteria_are_refused():
    task, problem = known_problem(chain_task(1, noise=1e-2, evaluation={"kind": "ucb"}))
    planner = task.planner({"plugin": "ilqr"})
    plan = planner.plan(problem, None, np.random.default_rng(0))
    assert plan.value >= plan.info["start"]
    problem.criterion = Delegating()
    with pytest.raises(tddp.TddpError, match="expected-reward criteria"):
        planner.plan(problem, None, np.random.default_rng(0))


def test_the_learning_loop_runs_with_ilqr_and_starts_from_the_database(tmp_path):
    spec = yaml.safe_load(LEARN_TASK.read_text())
    spec["planner"] = {"plugin": "ilqr"}
    task = tddp.load_task(spec)
    result = tddp.learn(task, 12, tmp_path / "run.sqlite", seed=4, progress=False)
    assert len(result.rewards) == 12
    with tddp.Database(tmp_path / "run.sqlite") as database:
        plans = [p for e in database.episodes() for p in database.plans(e.id)]
        planned = [p for p in plans if np.isfinite(p.value)]  # NaN: models not ready yet
        assert planned and all(p.planner == "ilqr" for p in plans)
        # The start is at least as good as every past action sequence under J.
        problem = task.problem("start", task.belief("start", {"p": 0.2}))
        past = problem.past_actions(database, 10)
        assert len(past)
        planner = task.planner({"plugin": "ilqr", "init_samples": 1})
        [(start, _)] = planner.starts(problem, database, np.random.default_rng(0))
        values = problem.evaluate(np.vstack([start, past]), gradient=False).value
        assert values[0] >= values[1:].max()


# -- bifurcations -----------------------------------------------------------------------------


def _linear(a, b=None, c=0.0, noise=0.0):
    block = {"plugin": "linear", "A": [[a]], "c": [c], "noise": [[noise]]}
    if b is not None:
        block["B"] = [[b]]
    return block


def _reward(target, weight=1.0):
    return {"plugin": "quadratic", "target": {"y": target}, "weight": {"y": weight}}


def bifurcation_task(outer, inner, noise=1e-2, half_width=1.0):
    """start (u) -> mid (w), which branches into s and f with p = ``outer``(m, w); s (v)
    branches again into s2 and f2 with p = ``inner``(y, v) (nested weights). Linear-Gaussian
    processes, quadratic rewards on s, f, s2, f2."""
    bound = [-half_width, half_width]
    return {
        "name": "bifurcations",
        "stages": {
            "start": {"state": {"x": [-1, 1]}, "action": {"u": bound}},
            "mid": {
                "state": {"m": None},
                "action": {"w": bound},
                "bifurcation": {"branches": ["s", "f"], "model": outer},
            },
            "s": {
                "state": {"y": None},
                "action": {"v": bound},
                "reward": _reward(0.5),
                "bifurcation": {"branches": ["s2", "f2"], "model": inner},
            },
            "f": {"state": {"y": None}, "reward": _reward(-0.2, 2.0)},
            "s2": {"state": {"y": None}, "reward": _reward(1.0)},
            "f2": {"state": {"y": None}, "reward": _reward(0.0, 0.5)},
        },
        "processes": [
            {"from": ["start"], "to": "mid", "model": _linear(1.0, 1.0, noise=noise)},
            {"from": ["mid"], "to": "s", "model": _linear(1.0, 1.0, noise=noise)},
            {"from": ["mid"], "to": "f", "model": _linear(1.0, -1.0, 0.3, noise=noise)},
            {"from": ["s"], "to": "s2", "model": _linear(2.0, 0.5, 0.1, noise=noise)},
            {"from": ["s"], "to": "f2", "model": _linear(-1.0, 1.0, noise=noise)},
        ],
        "planner": {"plugin": "ilqr"},
    }


def constant(p, q):
    return {"plugin": "linear", "A": [[0.0], [0.0]], "B": [[0.0], [0.0]], "c": [p, q]}


def varying(a, b, c):
    """p = A·x + B·a + c for the stage's state x and action a (both 1-D)."""
    return {"plugin": "linear", "A": [[a[0]], [a[1]]], "B": [[b[0]], [b[1]]], "c": list(c)}


# Within [0, 1] wherever the tests' plans go; p_s + p_f ≠ 1 (parallel branches allowed).
OUTER = varying((0.15, -0.1), (0.2, -0.1), (0.5, 0.45))
INNER = varying((0.1, 0.0), (-0.2, 0.15), (0.55, 0.4))
BIFURCATIONS = {
    "constant": (constant(0.7, 0.5), constant(0.6, 0.3)),
    "outer-varying": (OUTER, constant(0.6, 0.3)),
    "both-varying": (OUTER, INNER),
}


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=lambda e: e["kind"])
@pytest.mark.parametrize("probabilities", list(BIFURCATIONS))
@pytest.mark.parametrize("seed", range(2))
def test_the_quadratic_through_bifurcations_is_exact_with_linear_probabilities(
    probabilities, seed, evaluation
):
    """Linear models and linear p: J is a polynomial whose Hessian, the cross terms of
    p_b·J_b and of nested p's included, is the expansion's (central differences)."""
    spec = bifurcation_task(*BIFURCATIONS[probabilities], half_width=0.4)
    spec["evaluation"] = evaluation
    task, problem = known_problem(spec, seed)
    flat = problem.random(np.random.default_rng(seed), 1)[0]
    quadratic = gauss_newton(problem, flat)
    probabilities_at = quadratic.result.rollout.probabilities
    assert all(np.all((p > 0) & (p < 1)) for p in probabilities_at.values())  # none clipped
    assert np.allclose(quadratic.gradient, central_gradient(problem, flat), rtol=1e-6, atol=1e-8)
    assert np.allclose(quadratic.hessian, central_hessian(problem, flat), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("seed", range(3))
def test_constant_bifurcations_reach_the_closed_form_optimum_in_two_iterations(seed):
    spec = bifurcation_task(*BIFURCATIONS["constant"], half_width=50.0)
    task, problem = known_problem(spec, seed)
    optimum, unique = closed_form_optimum(problem)
    assert np.all(np.abs(optimum) < 50.0)
    plan = task.plan("start", problem.belief["start"][0], seed=seed)
    assert plan.planner == "ilqr" and plan.iterations <= 2
    assert plan.info["stop"] == "converged"
    best = problem.evaluate(optimum[None], gradient=False).value[0]
    assert plan.value == pytest.approx(best, abs=1e-9)
    if unique:
        assert np.allclose(plan.vector, optimum, atol=1e-6)


@pytest.mark.parametrize("probabilities", ["outer-varying", "both-varying"])
@pytest.mark.parametrize("seed", range(4))
def test_action_dependent_bifurcations_never_end_below_the_start_and_match_gd(probabilities, seed):
    """With p depending on the state and the action J is not concave; ilqr ends at least
    at its start and at gd's optimum (to 1e-4 in J) and L-BFGS-B's (best of 5 starts, to
    1e-8 in J)."""
    spec = bifurcation_task(*BIFURCATIONS[probabilities], half_width=1.0)
    task, problem = known_problem(spec, seed)
    plan = task.planner().plan(problem, None, np.random.default_rng(seed))
    assert plan.value >= plan.info["start"]
    again = problem.evaluate(plan.vector[None], gradient=False).value[0]
    assert plan.value == pytest.approx(again, rel=1e-12)
    gd = task.planner({"plugin": "gd", "noise": False}).plan(
        problem, None, np.random.default_rng(seed)
    )
    assert plan.value == pytest.approx(gd.value, abs=1e-4)
    _, reference = bounded_reference(problem)
    assert plan.value >= reference - 1e-8
