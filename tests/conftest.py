"""Shared fixtures and task builders for the tests."""

from __future__ import annotations

import numpy as np
import pytest


def linear_block(rng, out_dim, state_dim, action_dim, noise=1e-3, scale=0.6):
    block = {
        "plugin": "linear",
        "A": (scale * rng.standard_normal((out_dim, state_dim))).tolist(),
        "c": rng.standard_normal(out_dim).tolist(),
    }
    if action_dim:
        block["B"] = rng.standard_normal((out_dim, action_dim)).tolist()
    if noise:
        root = rng.standard_normal((out_dim, out_dim)) * np.sqrt(noise)
        block["noise"] = (root @ root.T + noise * np.eye(out_dim)).tolist()
    return block


def quadratic_reward(rng, names):
    return {
        "plugin": "quadratic",
        "target": {n: float(rng.uniform(-1, 1)) for n in names},
        "weight": {n: float(rng.uniform(0.2, 2.0)) for n in names},
    }


def stage_block(rng, name, dim, action_dim, reward=True, bounded=False):
    names = [f"{name}_{i}" for i in range(dim)]
    stage = {"state": {n: ([-2.0, 2.0] if bounded else None) for n in names}}
    if action_dim:
        stage["action"] = {f"u{i}": [-1.0, 1.0] for i in range(action_dim)}
    if reward:
        stage["reward"] = quadratic_reward(rng, names)
    return stage


def chain_task(seed=0, n_stages=10, noise=1e-3, evaluation=None, action_every=2):
    """A chain of linear processes; stages without actions in between."""
    rng = np.random.default_rng(seed)
    dims = rng.integers(1, 4, size=n_stages)
    stages, processes = {}, []
    for i in range(n_stages):
        has_action = i < n_stages - 1 and i % action_every == 0
        adim = int(rng.integers(1, 3)) if has_action else 0
        stages[f"s{i}"] = stage_block(
            rng, f"s{i}", int(dims[i]), adim, reward=i > 0, bounded=i == 0
        )
        if i:
            prev = stages[f"s{i - 1}"]
            prev_adim = len(prev.get("action", {}))
            processes.append(
                {
                    "from": [f"s{i - 1}"],
                    "to": f"s{i}",
                    "model": linear_block(rng, int(dims[i]), int(dims[i - 1]), prev_adim, noise),
                }
            )
    return {
        "name": "chain",
        "stages": stages,
        "processes": processes,
        "evaluation": evaluation or {"kind": "sum"},
        "planner": {"plugin": "random"},
    }


def branch_merge_task(seed=0, noise=1e-3, evaluation=None):
    """root -> (left, right) branch, then (left, right) -> merged -> end."""
    rng = np.random.default_rng(seed)
    stages = {
        "root": stage_block(rng, "root", 2, 2, reward=False, bounded=True),
        "left": stage_block(rng, "left", 2, 1),
        "right": stage_block(rng, "right", 3, 0),
        "merged": stage_block(rng, "merged", 2, 1),
        "end": stage_block(rng, "end", 1, 0),
    }
    processes = [
        {"from": ["root"], "to": "left", "model": linear_block(rng, 2, 2, 2, noise)},
        {"from": ["root"], "to": "right", "model": linear_block(rng, 3, 2, 2, noise)},
        {"from": ["left", "right"], "to": "merged", "model": linear_block(rng, 2, 5, 1, noise)},
        {"from": ["merged"], "to": "end", "model": linear_block(rng, 1, 2, 1, noise)},
    ]
    return {
        "name": "branch-merge",
        "stages": stages,
        "processes": processes,
        "evaluation": evaluation or {"kind": "sum"},
        "planner": {"plugin": "random"},
    }


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
