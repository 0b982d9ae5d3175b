"""∂J/∂a of the backward pass (Eq. 9, 10 on the DAG) against central differences of J."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import branch_merge_task, chain_task

import tddp
from tddp.core.evaluation import forward

EVALUATIONS = [{"kind": "sum"}, {"kind": "ucb", "f_ucb": 1.0}, {"kind": "ucb", "f_ucb": -0.7}]


def central_gradient(problem, flat, criterion=None, h=1e-6):
    grad = np.zeros_like(flat)
    for k in range(flat.size):
        step = np.zeros_like(flat)
        step[k] = h
        up = problem.evaluate((flat + step)[None], criterion, gradient=False).value[0]
        down = problem.evaluate((flat - step)[None], criterion, gradient=False).value[0]
        grad[k] = (up - down) / (2 * h)
    return grad


def start_problem(task, rng, stage=None):
    stage = stage or task.graph.order[0]
    info = task.graph.stages[stage]
    state = rng.uniform(-1, 1, info.dim)
    problem = task.problem(stage, {stage: (state, np.zeros((info.dim, info.dim)))})
    return problem, rng.uniform(-1, 1, problem.dim)


def assert_close(analytic, numeric, rtol=1e-6):
    scale = max(np.abs(numeric).max(), 1e-3)
    assert np.abs(analytic - numeric).max() <= rtol * scale, (analytic, numeric)


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=lambda e: f"{e['kind']}")
@pytest.mark.parametrize("seed", range(4))
def test_chain_of_ten_stages_with_actionless_stages(seed, evaluation):
    task = tddp.load_task(chain_task(seed, n_stages=10, evaluation=evaluation, action_every=3))
    assert any(task.graph.stages[s].action_dim == 0 for s in task.graph.order[:-1])
    problem, flat = start_problem(task, np.random.default_rng(seed))
    result = problem.evaluate(flat[None])
    assert_close(problem.flat_gradient(result)[0], central_gradient(problem, flat))


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=lambda e: f"{e['kind']}")
@pytest.mark.parametrize("seed", range(4))
def test_branch_and_merge(seed, evaluation):
    task = tddp.load_task(branch_merge_task(seed, evaluation=evaluation))
    problem, flat = start_problem(task, np.random.default_rng(seed))
    assert problem.plan_stages == ["root", "left", "merged"]
    result = problem.evaluate(flat[None])
    assert_close(problem.flat_gradient(result)[0], central_gradient(problem, flat))


def test_gradient_from_a_middle_stage_covers_only_later_actions():
    task = tddp.load_task(chain_task(3, n_stages=7, evaluation={"kind": "ucb"}, action_every=2))
    stage = "s2"
    problem, flat = start_problem(task, np.random.default_rng(0), stage)
    assert problem.plan_stages == ["s2", "s4"]
    result = problem.evaluate(flat[None])
    assert_close(problem.flat_gradient(result)[0], central_gradient(problem, flat))


def test_batched_gradient_equals_single_evaluations():
    task = tddp.load_task(branch_merge_task(5, evaluation={"kind": "ucb"}))
    problem, _ = start_problem(task, np.random.default_rng(5))
    flats = np.random.default_rng(1).uniform(-1, 1, (7, problem.dim))
    batch = problem.evaluate(flats)
    for i, flat in enumerate(flats):
        single = problem.evaluate(flat[None])
        np.testing.assert_allclose(batch.value[i], single.value[0], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(
            problem.flat_gradient(batch)[i],
            problem.flat_gradient(single)[0],
            rtol=1e-12,
            atol=1e-13,
        )


# -- nonlinear function models -----------------------------------------------------------


def nonlinear_task(noise=None, evaluation=None):
    """root (2) -a(2)-> mid (2) -> tip (2) -a(1)-> end (1); nonlinear maps."""

    def f1(x, a):
        return np.stack(
            [
                np.sin(x[:, 0] + a[:, 0]) + 0.3 * x[:, 1] * a[:, 1],
                np.cos(x[:, 1]) * a[:, 0] + 0.2 * a[:, 1] ** 2,
            ],
            axis=1,
        )

    def f2(x, a):
        return np.stack([np.tanh(x[:, 0] - x[:, 1]), x[:, 0] * x[:, 1] + 0.5 * x[:, 1]], axis=1)

    def f3(x, a):
        return (np.sin(x[:, 0]) + x[:, 1] * a[:, 0] - 0.3 * a[:, 0] ** 3)[:, None]

    def block(f):
        out = {"plugin": "function", "f": f}
        if noise:
            out["noise"] = noise
        return out

    def soft(x):
        return -np.log1p((x[:, 0] - 0.2) ** 2) + 0.1 * np.sin(3 * x[:, 0])

    return {
        "name": "nonlinear",
        "stages": {
            "root": {"state": {"p": [-1, 1], "q": [-1, 1]}, "action": {"u": [-1, 1], "v": [-1, 1]}},
            "mid": {
                "state": {"m0": None, "m1": None},
                "reward": {"plugin": "quadratic", "target": {"m0": 0.4, "m1": -0.2}},
            },
            "tip": {
                "state": {"t0": None, "t1": None},
                "action": {"w": [-1, 1]},
                "reward": {
                    "plugin": "quadratic",
                    "target": {"t0": 0.1},
                    "weight": {"t0": 1.5, "t1": 0.5},
                },
            },
            "end": {"state": {"e": None}, "reward": {"plugin": "function", "f": soft}},
        },
        "processes": [
            {"from": ["root"], "to": "mid", "model": block(f1)},
            {"from": ["mid"], "to": "tip", "model": block(f2)},
            {"from": ["tip"], "to": "end", "model": block(f3)},
        ],
        "evaluation": evaluation or {"kind": "sum"},
        "planner": {"plugin": "random"},
    }


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=lambda e: f"{e['kind']}")
@pytest.mark.parametrize("seed", range(3))
def test_noiseless_nonlinear_function_models_from_a_known_state(seed, evaluation):
    task = tddp.load_task(nonlinear_task(evaluation=evaluation))
    problem, flat = start_problem(task, np.random.default_rng(seed))
    result = problem.evaluate(flat[None])
    assert np.allclose(result.rollout.covs["end"], 0.0)
    # Function models' Jacobians are central differences themselves (step 1e-6 relative).
    assert_close(
        problem.flat_gradient(result)[0], central_gradient(problem, flat, h=1e-5), rtol=1e-6
    )


class FrozenCovariance:
    """Wraps a model so that its output covariance stays what it was at the nominal actions."""

    def __init__(self, model, cov):
        self.model, self.cov, self.ready, self.learned = model, cov, True, False

    def predict(self, mean, cov):
        mean_out, _, jac = self.model.predict(mean, cov)
        return mean_out, self.cov, jac


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=lambda e: f"{e['kind']}")
@pytest.mark.parametrize("seed", range(3))
def test_noisy_nonlinear_with_quadratic_rewards_is_exact_with_frozen_covariances(seed, evaluation):
    spec = nonlinear_task(noise=[0.02, 0.01], evaluation=evaluation)
    spec["processes"][2]["model"]["noise"] = 0.03
    spec["stages"]["end"]["reward"] = {"plugin": "quadratic", "target": {"e": 0.3}}
    task = tddp.load_task(spec)
    problem, flat = start_problem(task, np.random.default_rng(seed))
    result = problem.evaluate(flat[None])
    rollout = forward(task.graph, problem.stage, problem.belief, problem.split(flat[None]))
    for process in task.graph.processes:
        process.model = FrozenCovariance(process.model, rollout.covs[process.output])
    assert_close(
        problem.flat_gradient(result)[0], central_gradient(problem, flat, h=1e-5), rtol=1e-6
    )
