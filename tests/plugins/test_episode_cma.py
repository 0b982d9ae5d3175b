"""``episode_cma``: model-free CMA-ES on episode rewards."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import tddp

# R = −(r − 0.4)² with r = p + u + 0.5·v: a whole line of best action sequences.
SPEC = {
    "name": "episode-cma",
    "stages": {
        "a": {"state": {"p": [-0.2, 0.2]}, "action": {"u": [-1.0, 1.0]}},
        "b": {
            "state": {"q": None},
            "action": {"v": [-1.0, 1.0]},
        },
        "c": {
            "state": {"r": None},
            "reward": {"plugin": "quadratic", "target": {"r": 0.4}, "weight": {"r": 1.0}},
        },
    },
    "processes": [
        {"from": ["a"], "to": "b", "model": {"plugin": "lwr"}},
        {"from": ["b"], "to": "c", "model": {"plugin": "lwr"}},
    ],
    "planner": {"plugin": "episode_cma", "population": 6, "sigma": 0.3},
    "environment": {
        "plugin": "simulated",
        "truth": {
            "b": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]},
            "c": {"plugin": "linear", "A": [[1.0]], "B": [[0.5]]},
        },
    },
}


def rewards(tmp_path, name, episodes, spec=SPEC, seed=0):
    task = tddp.load_task(copy.deepcopy(spec))
    result = tddp.learn(task, episodes, tmp_path / f"{name}.sqlite", seed=seed, progress=False)
    return result


def test_it_improves_the_episode_reward_without_a_model(tmp_path):
    result = rewards(tmp_path, "run", 90)
    values = np.array([e.total_reward for e in result.episodes])
    assert len(values) == 90
    first, last = values[:12].mean(), values[-12:].mean()
    assert last > first
    # Uniform random actions average −0.59; the best open-loop sequence −var(p) = −0.0133
    # (an open-loop plan cannot cancel the start state p).
    assert first < -0.1
    assert last > -0.04
    assert {e.status for e in result.episodes} == {"done"}


def test_plans_are_a_function_of_the_database(tmp_path):
    whole = rewards(tmp_path, "whole", 20).rewards
    rewards(tmp_path, "resumed", 8)
    resumed = rewards(tmp_path, "resumed", 20)
    assert resumed.skipped == 8
    assert len(resumed.episodes) == 12
    task = tddp.load_task(copy.deepcopy(SPEC))
    with tddp.Database(tmp_path / "resumed.sqlite", task.name, task.hash, reuse=True) as db:
        stored = [row.total_reward for row in db.episodes("done")]
    assert stored == whole
    other = copy.deepcopy(SPEC)
    other["planner"]["seed"] = 7
    assert rewards(tmp_path, "seed7", 20, other).rewards != whole


def test_linear_policy_uses_the_start_state(tmp_path):
    spec = copy.deepcopy(SPEC)
    spec["planner"]["policy"] = "linear"
    result = rewards(tmp_path, "linear", 24, spec)
    task = tddp.load_task(copy.deepcopy(spec))
    with tddp.Database(tmp_path / "linear.sqlite", task.name, task.hash, reuse=True) as db:
        rows = db.episodes("done")
        u = [db.actions_from(row.id, ["a"])["a"][0] for row in rows]
    assert len(result.episodes) == 24
    assert np.all(np.abs(u) <= 1.0)


def test_the_value_of_a_plan_is_unknown():
    task = tddp.load_task(copy.deepcopy(SPEC))
    plan = task.plan("a", {"p": 0.0}, seed=0)
    assert plan.planner == "episode_cma"
    assert np.isnan(plan.value)
    assert set(plan.actions) == {"a", "b"}
    assert not plan.random


@pytest.mark.parametrize("block", [{"sigma": 0}, {"population": 1}, {"policy": "tree"}])
def test_bad_options_are_refused(block):
    spec = copy.deepcopy(SPEC)
    spec["planner"].update(block)
    with pytest.raises(tddp.ValidationError):
        tddp.load_task(spec)


def _linear(a=1.0, b=None):
    block = {"plugin": "linear", "A": [[a]]}
    if b is not None:
        block["B"] = [[b]]
    return block


def _stage(action=None, reward=False):
    stage = {"state": {"y": None}}
    if action:
        stage["action"] = {action: [-1.0, 1.0]}
    if reward:
        stage["reward"] = {"plugin": "quadratic", "target": {"y": 0.3}}
    return stage


def test_a_task_selecting_among_skills_is_refused_by_name():
    spec = {
        "name": "skills",
        "stages": {
            "start": {"state": {"x": [-1, 1]}, "select": ["a", "b"]},
            "a": _stage("u"),
            "b": _stage("v"),
            "ya": _stage(reward=True),
            "yb": _stage(reward=True),
        },
        "processes": [
            {"from": ["start"], "to": "a", "model": _linear()},
            {"from": ["start"], "to": "b", "model": _linear()},
            {"from": ["a"], "to": "ya", "model": _linear(1.0, 1.0)},
            {"from": ["b"], "to": "yb", "model": _linear(1.0, 1.0)},
        ],
        "planner": {"plugin": "episode_cma"},
    }
    task = tddp.load_task(spec)
    with pytest.raises(tddp.TddpError, match=r"selects a skill at 'start' \(one of \['a', 'b'\]\)"):
        task.planner()
    # One skill is no choice: the search is over its actions.
    spec["stages"]["start"]["select"] = ["a"]
    for name in ("b", "yb"):
        del spec["stages"][name]
    spec["processes"] = [p for p in spec["processes"] if p["to"] not in ("b", "yb")]
    single = tddp.load_task(spec)
    plan = single.plan("start", {"x": 0.2}, seed=0)
    assert plan.selections == {"start": "a"} and set(plan.actions) == {"a"}


def test_a_later_plan_takes_its_own_stages_of_the_candidate_where_branches_act():
    """root feeds left (then left2) and right; in graph order right sits between left and
    left2, so the plan from left must skip right's entry of the candidate."""
    spec = {
        "name": "branches",
        "stages": {
            "root": {"state": {"x": [-1, 1]}, "action": {"u": [-1.0, 1.0]}},
            "left": _stage("v"),
            "right": _stage("w"),
            "left2": _stage("z"),
            "end": _stage(reward=True),
            "right_end": _stage(reward=True),
        },
        "processes": [
            {"from": ["root"], "to": "left", "model": _linear(1.0, 1.0)},
            {"from": ["root"], "to": "right", "model": _linear(1.0, 1.0)},
            {"from": ["left"], "to": "left2", "model": _linear(1.0, 1.0)},
            {"from": ["left2"], "to": "end", "model": _linear(1.0, 1.0)},
            {"from": ["right"], "to": "right_end", "model": _linear(1.0, 1.0)},
        ],
        "planner": {"plugin": "episode_cma", "sigma": 0.3},
    }
    task = tddp.load_task(spec)
    assert task.graph.order[:4] == ["root", "left", "right", "left2"]
    whole = task.plan("root", {"x": 0.1}, seed=0)
    later = task.plan("left", {"y": 0.2}, observed={"root": {"x": 0.1}}, seed=0)
    assert set(later.actions) == {"left", "left2"}
    assert later.actions["left"] == whole.actions["left"]
    assert later.actions["left2"] == whole.actions["left2"]
    assert whole.actions["right"] != whole.actions["left2"]
