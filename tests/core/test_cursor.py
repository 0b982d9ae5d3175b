"""The one episode cursor and the one action check, as the learning loop, the Gymnasium
adapter and the environment checker use them."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import tddp
from tddp.core import registry
from tddp.core.cursor import EpisodeCursor
from tddp.core.episode import run_episode
from tddp.testing import check_environment


def _linear(a=1.0, b=None):
    block = {"plugin": "linear", "A": [[a]]}
    if b is not None:
        block["B"] = [[b]]
    return block


# start selects skill a (y = x + u) or b (y = x + v); the truth is the task's own models.
SKILLS = {
    "name": "cursor-skills",
    "stages": {
        "start": {"state": {"x": [-1.0, 1.0]}, "select": ["a", "b"]},
        "a": {"state": {"xa": None}, "action": {"u": [-0.3, 0.3]}},
        "b": {"state": {"xb": None}, "action": {"v": [-0.3, 0.3]}},
        "ya": {"state": {"y": None}, "reward": {"plugin": "quadratic", "target": {"y": 0.5}}},
        "yb": {"state": {"y": None}, "reward": {"plugin": "quadratic", "target": {"y": -0.5}}},
    },
    "processes": [
        {"from": ["start"], "to": "a", "model": _linear()},
        {"from": ["start"], "to": "b", "model": _linear()},
        {"from": ["a"], "to": "ya", "model": _linear(1.0, 1.0)},
        {"from": ["b"], "to": "yb", "model": _linear(1.0, 1.0)},
    ],
    "planner": {"plugin": "random"},
    "environment": {"plugin": "simulated"},
}


def _nan_reward(x):
    return np.full(len(x), np.nan)


def test_the_cursor_steps_a_skill_graph_in_the_graphs_order():
    task = tddp.load_task(SKILLS)
    env = task.environment()
    cursor = EpisodeCursor(task.graph, env)
    assert set(cursor.reset(3)) == {"start"}
    assert cursor.next_stage() == "start"  # a selection is a decision too
    assert set(cursor.select("start", "b")) == {"b"}
    assert cursor.next_stage() == "b"
    assert cursor.unobserved() == ["yb"]  # the stages of skill a are not due
    assert set(cursor.act("b", np.array([0.1]))) == {"yb"}
    assert cursor.next_stage() is None and cursor.unobserved() == []
    cursor.finish()
    assert set(cursor.rewards()) == {"yb"}
    env.close()


def test_an_unobserved_stage_fails_the_episode():
    task = tddp.load_task(SKILLS)
    cursor = EpisodeCursor(task.graph, task.environment())
    cursor.reset(0)
    cursor.select("start", "a")
    with pytest.raises(tddp.EpisodeFailure, match=r"without observing \['a', 'ya'\]"):
        cursor.states.pop("a")
        cursor.finish()


def test_a_reward_that_is_not_finite_is_the_rewards_fault():
    spec = copy.deepcopy(SKILLS)
    spec["stages"]["yb"]["reward"] = {"plugin": "function", "f": _nan_reward}
    task = tddp.load_task(spec)
    cursor = EpisodeCursor(task.graph, task.environment())
    with pytest.raises(tddp.PluginFault, match=r"reward .* stage 'yb'.*\[nan\]"):
        cursor.rewards({"yb": np.array([0.0])})


class NoSkills(tddp.Environment):
    """Observes the start and refuses every skill as a plain bug would."""

    def reset(self, seed):
        return {"start": np.array([0.2])}

    def select(self, stage, skill):
        raise ValueError("no such gripper")


registry.register("environment", "test-cursor-no-skills", NoSkills)


def _no_skills() -> tddp.Task:
    spec = copy.deepcopy(SKILLS)
    spec["environment"] = {"plugin": "test-cursor-no-skills"}
    return tddp.load_task(spec)


def test_a_failing_select_is_blamed_on_the_environment_in_the_learning_loop():
    task = _no_skills()
    result = run_episode(task, task.environment(), None, 0, 0)
    assert result.status == "failed"
    assert "environment" in result.reason and "select(start)" in result.reason
    assert "ValueError: no such gripper" in result.reason


def test_the_environment_checker_drives_selections_through_the_cursor():
    report = check_environment(tddp.load_task(SKILLS))
    assert report.stages[0] == "start" and len(report.stages) == 3
    assert "deterministic for a seed" in report.checks


# -- the Gymnasium adapter gains the learning loop's checks --------------------------------


def test_gymnasium_a_non_finite_reward_fails_the_episode():
    pytest.importorskip("gymnasium")
    from tddp.gymnasium_env import TaskEnv

    spec = copy.deepcopy(SKILLS)
    for name in ("ya", "yb"):
        spec["stages"][name]["reward"] = {"plugin": "function", "f": _nan_reward}
    env = TaskEnv(spec, failure_reward=-3.0)
    env.reset(seed=0)
    env.step({"start": 0, "a": [0.0], "b": [0.0]})
    _, reward, terminated, _, info = env.step([0.1])
    assert terminated and reward == -3.0  # not NaN
    assert "reward" in info["failure"] and "stage 'ya'" in info["failure"]


def test_gymnasium_a_failing_select_is_the_environments_fault():
    pytest.importorskip("gymnasium")
    from tddp.gymnasium_env import TaskEnv

    env = TaskEnv(_no_skills(), failure_reward=-1.0)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step({"start": 1, "a": [0.0], "b": [0.0]})
    assert terminated and reward == -1.0
    assert "select(start)" in info["failure"] and "no such gripper" in info["failure"]


# -- the one action check -----------------------------------------------------------------


def test_check_action_takes_rounding_past_a_bound_as_the_bound():
    task = tddp.load_task(SKILLS)
    info = task.graph.stages["a"]  # u in [-0.3, 0.3]
    slack = tddp.ACTION_TOLERANCE * 0.6
    assert info.check_action([0.1]).tolist() == [0.1]
    assert info.check_action([0.3 + 0.5 * slack]).tolist() == [0.3]
    assert task.check_action("a", [-0.3 - 0.5 * slack]).tolist() == [-0.3]
    with pytest.raises(tddp.TddpError, match=r"stage 'a': a.u = 0.30009 is outside its bounds"):
        info.check_action([0.3 + 1.5 * slack])
    with pytest.raises(tddp.TddpError, match="a.u = nan is outside"):
        info.check_action([math.nan])
    with pytest.raises(tddp.TddpError, match=r"stage 'a': expected 1 value\(s\) \(u\), got 2"):
        info.check_action([0.0, 0.0])
    assert info.check_action([0.3 + 0.5], tol=1.0).tolist() == [0.3]


def test_environments_check_actions_with_the_task():
    task = tddp.load_task(SKILLS)
    env = task.environment()
    env.reset(0)
    env.select("start", "a")
    slack = tddp.ACTION_TOLERANCE * 0.6
    observed = env.step("a", np.array([0.3 + 0.5 * slack]))  # rounding: the bound
    state = env.states["a"][0]
    assert observed["ya"][0] == pytest.approx(state + 0.3, abs=1e-12)
    env.reset(0)
    env.select("start", "a")
    with pytest.raises(tddp.TddpError, match="a.u = 0.31 is outside"):
        env.step("a", np.array([0.31]))
