"""The synthetic chain of ``chain_outliers.py``: its true processes, reward and episodes.

A copy of the chain that ``bench/plan.py`` benchmarks planners on (as it was at
``d77d435``, where ``chain-outliers.json`` was made), so that this analysis reads
nothing from bench/: the true functions here, the task on learned LWR models in
``chain.yaml``. ``test_why_lwrex.py`` re-plans one recorded seed and gets the recorded
values, so the copy is the chain the results were made with.

States 2-D, 3-D, 5-D, 4-D, 2-D (x0 … x4); actions 1-D at x0, 2-D at x1, none after.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

import tddp

START = np.array([0.3, 0.6])
MOVE_WEIGHT = 0.5  # penalty on the receiver motion at x2 (as the paper's reward)
TASK = Path(__file__).resolve().parent / "chain.yaml"


def f0(x, a):  # x0 (2) + a0 (1) -> x1 (3): receiver position moves with the grasp height
    h = a[:, 0]
    return np.stack([x[:, 0] + 0.1 * np.sin(3 * h), x[:, 1] - 0.1 * h**2, h], axis=1)


def f1(x, a):  # x1 (3) + a1 (2) -> x2 (5): relative pouring position, receiver motion
    px, pz = a[:, 0], a[:, 1]
    return np.stack(
        [
            np.tanh(0.5 * px * x[:, 2]),
            0.3 * pz**2 - 0.1 * x[:, 1],
            0.5 * np.sin(px),
            px - x[:, 0],
            pz - 0.5 * x[:, 2],
        ],
        axis=1,
    )


def f2(x, a):  # x2 (5) -> x3 (4): flow position, width and height
    return np.stack(
        [
            x[:, 3] + 0.2 * x[:, 0],
            x[:, 4] * (1 + x[:, 1]),
            x[:, 2] ** 2 + 0.05,
            x[:, 4] - 0.1 * x[:, 0],
        ],
        axis=1,
    )


def f3(x, a):  # x3 (4) -> x4 (2): amount received, minus the spill
    flow = np.exp(-(x[:, 0] ** 2 + (x[:, 1] - 0.2) ** 2) / 0.2)
    return np.stack([flow, -x[:, 2] - 0.5 * (x[:, 3] - 0.1) ** 2], axis=1)


def true_reward(x2, x4):
    """The chain's reward of x2 and x4 (B,): the task's quadratic and linear rewards."""
    return x4[:, 0] + x4[:, 1] - MOVE_WEIGHT * (x2[:, 0] ** 2 + x2[:, 1] ** 2)


def true_rollout(x0, a0, a1):
    """The states x0 … x4 (each (B, dim)) of the true processes from x0 (B, 2)."""
    x1 = f0(x0, a0)
    x2 = f1(x1, a1)
    x3 = f2(x2, None)
    x4 = f3(x3, None)
    return [x0, x1, x2, x3, x4]


def true_j(x0, actions):
    """True J for actions (B, 3) = [a0, a1] from start state x0 (2,)."""
    actions = np.atleast_2d(actions)
    xs = true_rollout(np.broadcast_to(x0, (len(actions), 2)), actions[:, :1], actions[:, 1:])
    return true_reward(xs[2], xs[4])


def task(expectation: bool) -> tddp.Task:
    """``chain.yaml`` with every LWR model's expectation improvement on or off."""
    spec = yaml.safe_load(TASK.read_text(encoding="utf-8"))
    for process in spec["processes"]:
        process["model"]["expectation"] = expectation
    return tddp.load_task(spec)


class Episodes:
    """The training episodes as a database (best_episodes / observations / actions_from)."""

    def __init__(self, states, actions, rewards):
        self.states, self.actions, self.rewards = states, actions, rewards

    def best_episodes(self, k, min_reward=None):
        order = np.argsort(-self.rewards, kind="stable")
        rows = [
            type("Row", (), {"id": int(i), "total_reward": float(self.rewards[i])})()
            for i in order
            if min_reward is None or self.rewards[i] >= min_reward
        ]
        return rows[:k]

    def observations(self, episode):
        out = {}
        for n, name in enumerate(["x0", "x1", "x2", "x3", "x4"]):
            obs = type("Observation", (), {})()
            obs.state = self.states[n][episode]
            obs.action = self.actions.get(name, [None] * (episode + 1))[episode]
            out[name] = obs
        return out

    def actions_from(self, episode, stages):
        recorded = self.observations(episode)
        return {s: recorded[s].action for s in stages if recorded[s].action is not None}
