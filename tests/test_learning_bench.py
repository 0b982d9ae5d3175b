"""The learning testbed (bench/learning/testbed.py) and its runner (bench/learning.py).

The closed-form optimum is checked against the environment itself: the noise-free reward
at the optimal actions, the expected reward of the optimal closed-loop policy over many
seeded episodes, and the rate of the pushes. A tiny run of the runner checks the
structure of what it writes.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "bench" / "learning"))

import learning  # noqa: E402
import testbed  # noqa: E402

import tddp  # noqa: E402
from tddp.experiments.statistics import wilson  # noqa: E402
from tddp.testing import check_environment  # noqa: E402

TASK = ROOT / "bench" / "learning" / "testbed.yaml"


def task_with(**environment):
    spec = yaml.safe_load(TASK.read_text())
    spec["environment"] = {"plugin": "testbed-chain", **environment}
    return tddp.load_task(spec)


def inverse_bend(value: float) -> float:
    """a in [-1, 1] with g(a) = value (g is increasing), by bisection."""
    lo, hi = -1.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if testbed.bend(mid) < value else (lo, mid)
    return 0.5 * (lo + hi)


def optimal_episode(env, seed: int) -> tuple[float, bool]:
    """The optimal closed-loop policy: a0 = −s, then a1 with g(a1) = d* + p."""
    s = env.reset(seed)["x0"][0]
    p = env.step("x0", np.array([-s]))["x1"][0]
    d = env.step("x1", np.array([inverse_bend(testbed.TARGET + p)]))["x2"][0]
    return float(testbed.peak(d)), env.pushed


def test_the_environment_keeps_the_plugin_contract():
    check_environment(task_with())


def test_the_noise_free_reward_at_the_optimal_actions_is_the_stated_optimum():
    env = task_with(pushes=0.0, noise=0.0).environment()
    for seed in range(5):
        s = env.reset(seed)["x0"][0]
        assert -0.2 <= s <= 0.2
        assert env.step("x0", np.array([-s]))["x1"][0] == pytest.approx(0.0, abs=1e-15)
        d = env.step("x1", np.array([0.5]))["x2"][0]
        assert d == pytest.approx(0.65, abs=1e-12)
        assert float(testbed.peak(d)) == pytest.approx(0.35, abs=1e-12)
    assert testbed.optimum(0.0, 0.0) == pytest.approx(0.35, abs=1e-15)
    # the reward plugin is the same function, and its width is a tenth of the action range
    reward = task_with().graph.stages["x2"].reward
    half = testbed.TARGET + np.array([[0.0], [0.1], [-0.1]])
    assert reward.value(half) == pytest.approx([0.35, 0.175, 0.175], abs=1e-12)


def test_the_reward_plugin_has_exact_derivatives():
    reward = task_with().graph.stages["x2"].reward
    x, h = np.array([[0.55], [0.65], [0.8]]), 1e-5
    numeric = (reward.value(x + h) - reward.value(x - h)) / (2 * h)
    assert reward.gradient(x)[:, 0] == pytest.approx(numeric, rel=1e-6, abs=1e-9)
    second = (reward.gradient(x + h) - reward.gradient(x - h))[:, 0] / (2 * h)
    assert reward.hessian(x)[:, 0, 0] == pytest.approx(second, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("pushes", [0.07, 0.0])
def test_the_optimal_policy_earns_the_closed_form_optimum(pushes):
    env = task_with(pushes=pushes, noise=0.01).environment()
    rewards = np.array([optimal_episode(env, seed)[0] for seed in range(3000)])
    se = rewards.std(ddof=1) / math.sqrt(rewards.size)
    assert abs(rewards.mean() - testbed.optimum(pushes, 0.01)) < 4 * se + 1e-12
    if pushes == 0.0:  # no push term: the optimum is 0.35·σ/√(σ² + η²) < 0.35
        assert testbed.optimum(0.0, 0.01) == pytest.approx(
            0.35 * testbed.SIGMA / math.hypot(testbed.SIGMA, 0.01)
        )


def test_pushes_happen_at_the_stated_rate_and_ruin_the_reward():
    env = task_with(pushes=0.07).environment()
    episodes = [optimal_episode(env, seed) for seed in range(3000)]
    pushed = [r for r, p in episodes if p]
    low, high = wilson(len(pushed), len(episodes))
    assert low <= 0.07 <= high
    assert max(pushed) < 1e-6 < min(r for r, p in episodes if not p)
    # deterministic per seed, and none without pushes
    assert [optimal_episode(env, seed) for seed in range(20)] == episodes[:20]
    clean = task_with(pushes=0.0).environment()
    assert not any(optimal_episode(clean, seed)[1] for seed in range(500))


def test_a_tiny_run_writes_the_table_and_its_data(tmp_path, capsys):
    learning.main(
        ["--seeds", "1", "--episodes", "4", "--conditions", "lwr+gd", "--workers", "0"]
        + ["--out", str(tmp_path), "--name", "tiny"]
    )
    data = json.loads((tmp_path / "tiny.json").read_text())
    assert data["seeds"] == 1 and data["episodes"] == 4 and data["window"] == [4, 4]
    assert set(data["summary"]) == {"lwr+gd/pushes", "lwr+gd/clean"}
    for name, entry in data["summary"].items():
        rewards = np.array(data["rewards"][name], dtype=float)
        assert rewards.shape == (1, 4) and np.isfinite(rewards).all()
        assert entry["optimum"] == pytest.approx(
            testbed.optimum(0.07 if name.endswith("pushes") else 0.0, 0.01)
        )
        assert entry["fraction"][0] == pytest.approx(rewards[0, 3] / entry["optimum"])
        low, mean, high = entry["fraction"][1], entry["fraction"][0], entry["fraction"][2]
        assert low <= mean <= high
        assert entry["stuck"][:2] == [int(entry["fraction"][0] < 0.2), 1]
        assert "minus_default" not in entry
    pushed, clean = (data["summary"][f"lwr+gd/{v}"] for v in ("pushes", "clean"))
    assert pushed["minus_clean"][0] == pytest.approx(pushed["per_seed"][0] - clean["per_seed"][0])
    assert "minus_clean" not in clean
    table = capsys.readouterr().out
    assert "lwr+gd/pushes" in table and "lwr+gd/clean" in table
    assert (tmp_path / "tiny" / "comparison.csv").exists()
