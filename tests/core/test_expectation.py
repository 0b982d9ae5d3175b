"""E[R] and var[R] (Eq. 3, 4) against the closed form and against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import chain_task

import tddp
from tddp.core.expectation import expand, moments, numeric_expansion


def closed_form_chain(spec, state, actions):
    """Means and covariances of a linear-Gaussian chain, computed independently."""
    mean, cov = np.asarray(state, float), np.zeros((len(state),) * 2)
    out = {}
    for process in spec["processes"]:
        model = process["model"]
        a = np.asarray(model["A"])
        mean_next = a @ mean + np.asarray(model["c"])
        stage_from = process["from"][0]
        if "B" in model:
            mean_next = mean_next + np.asarray(model["B"]) @ actions[stage_from]
        cov = a @ cov @ a.T + np.asarray(model.get("noise", np.zeros((a.shape[0],) * 2)))
        mean = mean_next
        out[process["to"]] = (mean, cov)
    return out


def quadratic_moments(reward, names, mean, cov):
    """x ~ N(m, S), R = -(x-t)ᵀW(x-t): E = -(m-t)ᵀW(m-t) - tr(WS),
    var = 2 tr(WSWS) + 4 (m-t)ᵀ W S W (m-t)."""
    t = np.array([reward["target"].get(n, 0.0) for n in names])
    w = np.diag([reward["weight"].get(n, 0.0) for n in names])
    d = mean - t
    expected = -d @ w @ d - np.trace(w @ cov)
    variance = 2 * np.trace(w @ cov @ w @ cov) + 4 * d @ w @ cov @ w @ d
    return expected, variance


@pytest.mark.parametrize("seed", range(5))
def test_linear_gaussian_chain_matches_closed_form(seed):
    spec = chain_task(seed, n_stages=8, noise=0.05, action_every=2)
    task = tddp.load_task(spec)
    rng = np.random.default_rng(seed)
    state = rng.uniform(-1, 1, task.graph.stages["s0"].dim)
    actions = {
        s: rng.uniform(-1, 1, task.graph.stages[s].action_dim)
        for s in task.graph.action_stages("s0")
    }
    named = {
        s: dict(zip(task.graph.stages[s].action_names, a, strict=True)) for s, a in actions.items()
    }
    result = task.evaluate("s0", state, named)
    truth = closed_form_chain(spec, state, actions)
    for stage, (mean, cov) in truth.items():
        np.testing.assert_allclose(result.beliefs[stage][0], mean, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(result.beliefs[stage][1], cov, rtol=1e-10, atol=1e-10)
        names = task.graph.stages[stage].context.state_names
        expected, variance = quadratic_moments(spec["stages"][stage]["reward"], names, mean, cov)
        assert abs(result.expected[stage] - expected) <= 1e-10 * max(1, abs(expected))
        assert abs(result.variance[stage] - variance) <= 1e-10 * max(1, abs(variance))
    assert result.value == pytest.approx(sum(result.expected.values()), abs=1e-12)


def test_half_hessian_against_monte_carlo_for_a_quadratic():
    """A = H/2: the E[R] correction is tr(AΣ), not tr(HΣ) as in the authors' code."""
    rng = np.random.default_rng(0)
    task = tddp.load_task(chain_task(0, n_stages=2, noise=0.2))
    reward = task.graph.stages["s1"].reward
    dim = task.graph.stages["s1"].dim
    mean = rng.uniform(-1, 1, (1, dim))
    root = rng.standard_normal((dim, dim)) * 0.4
    cov = (root @ root.T)[None]
    expected, variance = moments(expand(reward, mean, cov), cov)
    samples = rng.multivariate_normal(mean[0], cov[0], size=200_000)
    values = reward.value(samples)
    se = values.std() / np.sqrt(values.size)
    assert abs(expected[0] - values.mean()) < 4 * se
    assert variance[0] == pytest.approx(values.var(), rel=0.02)


def test_nonlinear_function_model_against_monte_carlo():
    """sin map + quadratic reward. The linearisation error of the mean is ≈ ½ f''σ², so with
    σ = 0.05 per input the expected reward is off by at most ~1e-3 here; we allow 3e-3 plus
    four Monte Carlo standard errors (1e5 samples)."""

    def f(x, a):
        return np.stack([np.sin(2 * x[:, 0]) + a[:, 0], np.cos(x[:, 1]) * x[:, 0]], axis=1)

    spec = {
        "name": "mc",
        "stages": {
            "s0": {"state": {"p": [-1, 1], "q": [-1, 1]}, "action": {"u": [-1, 1]}},
            "s1": {
                "state": {"y0": None, "y1": None},
                "reward": {
                    "plugin": "quadratic",
                    "target": {"y0": 0.5, "y1": -0.1},
                    "weight": {"y0": 1.0, "y1": 2.0},
                },
            },
        },
        "processes": [
            {
                "from": ["s0"],
                "to": "s1",
                "model": {"plugin": "function", "f": f, "noise": [1e-3, 2e-3]},
            }
        ],
        "planner": {"plugin": "random"},
    }
    task = tddp.load_task(spec)
    mean = np.array([0.3, -0.4])
    sigma = 0.05
    cov = np.eye(2) * sigma**2
    problem = task.problem("s0", {"s0": (mean, cov)})
    action = np.array([0.2])
    result = problem.evaluate(action[None], gradient=False)

    rng = np.random.default_rng(7)
    n = 100_000
    x = rng.multivariate_normal(mean, cov, size=n)
    y = f(x, np.full((n, 1), action[0])) + rng.multivariate_normal(
        np.zeros(2), np.diag([1e-3, 2e-3]), size=n
    )
    values = task.graph.stages["s1"].reward.value(y)
    se = values.std() / np.sqrt(n)
    assert abs(result.expected["s1"][0] - values.mean()) < 3e-3 + 4 * se
    assert result.variance["s1"][0] == pytest.approx(values.var(), rel=0.1)


def test_numeric_expansion_is_exact_for_a_quadratic_function():
    rng = np.random.default_rng(3)
    h = rng.standard_normal((3, 3))
    hessian = h + h.T
    grad = rng.standard_normal(3)

    def f(x):
        return 0.5 * np.einsum("bi,ij,bj->b", x, hessian, x) + x @ grad + 1.0

    mean = rng.standard_normal((4, 3))
    expansion = numeric_expansion(f, mean, np.full((4, 3), 0.3))
    np.testing.assert_allclose(expansion.hessian, np.broadcast_to(hessian, (4, 3, 3)), atol=1e-8)
    np.testing.assert_allclose(expansion.gradient, mean @ hessian + grad, atol=1e-8)


def test_function_reward_uses_a_window_scaled_to_the_belief():
    """A step reward under a wide belief: the window follows σ, so E[R] is finite and smooth
    rather than the value at the mean."""
    task = tddp.load_task(
        {
            "name": "step",
            "stages": {
                "a": {"state": {"x": [-1, 1]}, "action": {"u": [-1, 1]}},
                "b": {
                    "state": {"y": None},
                    "reward": {
                        "plugin": "function",
                        "f": lambda x: (np.abs(x[:, 0]) < 0.5).astype(float),
                    },
                },
            },
            "processes": [
                {
                    "from": ["a"],
                    "to": "b",
                    "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]], "noise": 0.02},
                }
            ],
            "planner": {"plugin": "random"},
        }
    )
    inside = task.evaluate("a", {"x": 0.0}, {"a": {"u": 0.0}})
    edge = task.evaluate("a", {"x": 0.0}, {"a": {"u": 0.45}})
    assert inside.expected["b"] == pytest.approx(1.0)
    assert 0.0 < edge.expected["b"] < 1.0
