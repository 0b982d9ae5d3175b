"""The Gymnasium adapter: spaces, rewards, determinism, errors, Gymnasium's checker."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import tddp  # noqa: E402
from tddp.gymnasium_env import TaskEnv  # noqa: E402

TOY = Path(__file__).parents[1] / "examples" / "tasks" / "toy-chain.yaml"

TWO_ACTIONS = {
    "name": "two-actions",
    "stages": {
        "a": {"state": {"p": [-1.0, 1.0]}, "action": {"u": [-1.0, 1.0]}},
        "b": {
            "state": {"q": None},
            "action": {"v": [0.0, 2.0], "w": [-1.0, 1.0]},
            "reward": {"plugin": "linear", "weight": {"q": 1.0}},
        },
        "c": {
            "state": {"r": None},
            "reward": {"plugin": "quadratic", "target": {"r": 0.5}, "weight": {"r": 2.0}},
        },
    },
    "processes": [
        {"from": ["a"], "to": "b", "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]}},
        {
            "from": ["b"],
            "to": "c",
            "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0, 0.5]]},
        },
    ],
    "planner": {"plugin": "random"},
    "environment": {
        "plugin": "simulated",
        "truth": {
            "b": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]},
            "c": {"plugin": "linear", "A": [[1.0]], "B": [[1.0, 0.5]], "noise": [[1.0e-4]]},
        },
    },
}


def test_passes_gymnasium_env_checker():
    check_env(TaskEnv(TOY), skip_render_check=True)
    check_env(TaskEnv(TWO_ACTIONS), skip_render_check=True)


def test_spaces_follow_the_task():
    env = TaskEnv(TWO_ACTIONS)
    assert env.action_stages == ["a", "b"]
    assert set(env.action_space.spaces) == {"a", "b"}
    np.testing.assert_array_equal(env.action_space["b"].low, [0.0, -1.0])
    np.testing.assert_array_equal(env.action_space["b"].high, [2.0, 1.0])
    assert env.observation_space["c"].shape == (1,)
    assert env.observation_space["next_stage"].n == 3


def test_one_step_per_action_stage_with_the_papers_rewards():
    env = TaskEnv(TWO_ACTIONS)
    obs, _ = env.reset(seed=3)
    assert obs["next_stage"] == 0 and obs["observed"].tolist() == [1, 0, 0]
    p = obs["a"][0]
    obs, reward, terminated, truncated, info = env.step({"a": [0.25], "b": [0.0, 0.0]})
    q = p + 0.25
    assert not terminated and not truncated and info["stage"] == "a"
    assert obs["next_stage"] == 1 and obs["observed"].tolist() == [1, 1, 0]
    assert obs["b"][0] == pytest.approx(q)
    assert reward == pytest.approx(q)  # R_b = q
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.5]))
    r = obs["c"][0]
    assert r == pytest.approx(q + 1.0 + 0.25, abs=0.05)  # truth noise 1e-4
    assert terminated and obs["next_stage"] == 2
    assert reward == pytest.approx(-2.0 * (r - 0.5) ** 2)
    with pytest.raises(tddp.TddpError, match="reset"):
        env.step({"a": [0.0]})


def test_same_seed_same_episode():
    def episode(seed):
        env = TaskEnv(TWO_ACTIONS)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs["a"].copy()]
        done = False
        while not done:
            obs, reward, done, _, _ = env.step(env.action_space.sample())
            out.append(reward)
        return out

    a, b, c = episode(5), episode(5), episode(6)
    np.testing.assert_array_equal(np.hstack(a), np.hstack(b))
    assert not np.array_equal(np.hstack(a), np.hstack(c))


def test_bad_actions_are_refused_with_the_stage_named():
    env = TaskEnv(TWO_ACTIONS)
    env.reset(seed=0)
    with pytest.raises(tddp.TddpError, match="stage 'a'.*outside"):
        env.step({"a": [3.0]})
    with pytest.raises(tddp.TddpError, match="stage 'a': expected 1"):
        env.step({"a": [0.0, 1.0]})
    with pytest.raises(tddp.TddpError, match="does not contain"):
        env.step({"b": [0.0, 0.0]})
    with pytest.raises(tddp.TddpError, match="outside"):
        env.step({"a": [float("nan")]})


def test_tasks_it_cannot_serve():
    spec = copy.deepcopy(TWO_ACTIONS)
    del spec["environment"]
    with pytest.raises(tddp.TddpError, match="no environment"):
        TaskEnv(spec)
    spec = copy.deepcopy(TWO_ACTIONS)
    for stage in spec["stages"].values():
        stage.pop("action", None)
    for process in spec["processes"]:
        process["model"].pop("B")
    spec["environment"]["truth"] = {
        name: {k: v for k, v in block.items() if k != "B"}
        for name, block in spec["environment"]["truth"].items()
    }
    with pytest.raises(tddp.TddpError, match="no stage with an action"):
        TaskEnv(spec)


def test_a_failed_episode_terminates_with_the_failure_reward():
    class Failing(tddp.Environment):
        class Config(tddp.PluginConfig):
            pass

        def reset(self, seed):
            return {"a": np.array([0.0])}

        def step(self, stage, action):
            raise tddp.EpisodeFailure("the robot dropped it")

    tddp.environment("test-gym-failing")(Failing)
    spec = copy.deepcopy(TWO_ACTIONS)
    spec["environment"] = {"plugin": "test-gym-failing"}
    env = TaskEnv(spec, failure_reward=-5.0)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step({"a": [0.0]})
    assert terminated and reward == -5.0 and info["failure"] == "the robot dropped it"


def _linear(a=1.0, b=None):
    block = {"plugin": "linear", "A": [[a]]}
    if b is not None:
        block["B"] = [[b]]
    return block


# The two-skill toy: start selects skill a (y = x + u, best at y = 0.5) or b (y = x + v,
# best at y = −0.5); the environment's truth is the task's own models.
SKILLS = {
    "name": "two-skills",
    "stages": {
        "start": {"state": {"x": [-1.0, 1.0]}, "select": ["a", "b"]},
        "a": {"state": {"xa": None}, "action": {"u": [-0.3, 0.3]}},
        "b": {"state": {"xb": None}, "action": {"v": [-0.3, 0.3]}},
        "ya": {
            "state": {"y": None},
            "reward": {"plugin": "quadratic", "target": {"y": 0.5}},
        },
        "yb": {
            "state": {"y": None},
            "reward": {"plugin": "quadratic", "target": {"y": -0.5}},
        },
    },
    "processes": [
        {"from": ["start"], "to": "a", "model": _linear()},
        {"from": ["start"], "to": "b", "model": _linear()},
        {"from": ["a"], "to": "ya", "model": _linear(1.0, 1.0)},
        {"from": ["b"], "to": "yb", "model": _linear(1.0, 1.0)},
    ],
    "planner": {"plugin": "gd"},
    "environment": {"plugin": "simulated"},
}


def acting_selection() -> dict:
    """SKILLS with an action at the selecting stage too: x' = x + w feeds both skills."""
    spec = copy.deepcopy(SKILLS)
    spec["stages"]["start"]["action"] = {"w": [-0.1, 0.1]}
    for process in spec["processes"][:2]:
        process["model"] = _linear(1.0, 1.0)
    return spec


def test_a_skill_graph_passes_gymnasium_env_checker():
    check_env(TaskEnv(SKILLS), skip_render_check=True)
    check_env(TaskEnv(acting_selection()), skip_render_check=True)


def test_a_selection_is_a_discrete_component_and_the_step_carries_the_skill_out():
    env = TaskEnv(SKILLS)
    assert env.action_stages == ["start", "a", "b"]
    assert env.action_space["start"] == gymnasium.spaces.Discrete(2)
    assert env.skills == {"start": ("a", "b")}
    for skill, index, target in [("a", 0, 0.5), ("b", 1, -0.5)]:
        obs, _ = env.reset(seed=2)
        x = obs["start"][0]
        obs, reward, terminated, _, info = env.step({"start": index, "a": [0.0], "b": [0.0]})
        assert info["skill"] == skill and reward == 0.0 and not terminated
        assert obs["next_stage"] == env.action_stages.index(skill)
        assert obs["observed"].tolist() == [1, skill == "a", skill == "b", 0, 0]
        obs, reward, terminated, _, info = env.step(np.array([0.2]))
        assert terminated and "failure" not in info, info
        assert reward == pytest.approx(-((x + 0.2 - target) ** 2))
        assert obs["next_stage"] == len(env.action_stages)
    # A skill by name, and a step on the entry alone.
    env.reset(seed=2)
    _, _, _, _, info = env.step("b")
    assert info["skill"] == "b"


def test_a_stage_that_acts_and_selects_has_both_components():
    env = TaskEnv(acting_selection())
    space = env.action_space["start"]
    assert set(space.spaces) == {"action", "skill"}
    obs, _ = env.reset(seed=1)
    x = obs["start"][0]
    obs, _, _, _, info = env.step({"start": {"action": [0.1], "skill": 1}})
    assert info["skill"] == "b" and obs["b"][0] == pytest.approx(x + 0.1)
    _, reward, terminated, _, _ = env.step([0.0])
    assert terminated and reward == pytest.approx(-((x + 0.1 + 0.5) ** 2))
    env.reset(seed=1)
    with pytest.raises(tddp.TddpError, match=r"stage 'start': expected a mapping with 'action'"):
        env.step({"start": 1})


def test_bad_skills_are_refused_with_the_stage_named():
    env = TaskEnv(SKILLS)
    env.reset(seed=0)
    for bad in [2, -1, "c", 0.5, [0, 1]]:
        with pytest.raises(tddp.TddpError, match=r"skill of stage 'start': expected the index"):
            env.step({"start": bad})


def test_the_return_of_a_planned_skill_is_its_predicted_value():
    """With noise-free truth equal to the task's models, the return of an episode that
    carries out the task's plan (skill and action) through the Gymnasium API is J."""
    task = tddp.load_task(SKILLS)
    env = TaskEnv(task)
    obs, _ = env.reset(seed=0)
    plan = task.plan("start", obs["start"], seed=0)
    skill = plan.selections["start"]
    _, first, _, _, _ = env.step({"start": env.skills["start"].index(skill)})
    _, second, terminated, _, _ = env.step(list(plan.actions[skill].values()))
    assert terminated
    evaluation = task.evaluate(
        "start", obs["start"], plan.actions, selections=plan.selections
    )  # the truth is the model, noise-free: J is the reward
    assert first + second == pytest.approx(evaluation.value, abs=1e-12)


def test_a_branch_that_did_not_happen_is_not_waited_for():
    """A bifurcation into s (p = 1) and f (p = 0): f is never observed, and the episode
    ends without a failure."""
    spec = copy.deepcopy(TWO_ACTIONS)
    spec["stages"]["f"] = {"state": {"r": None}}
    spec["stages"]["b"]["bifurcation"] = {
        "branches": ["c", "f"],
        "model": {"plugin": "linear", "A": [[0.0], [0.0]], "B": [[0.0] * 2] * 2, "c": [1, 0]},
    }
    spec["processes"].append({"from": ["b"], "to": "f", "model": _linear(1.0, None)})
    spec["processes"][-1]["model"]["B"] = [[0.0, 0.0]]
    env = TaskEnv(spec)
    env.reset(seed=0)
    env.step([0.0])
    obs, _, terminated, _, info = env.step([0.0, 0.0])
    assert terminated and "failure" not in info, info
    assert obs["observed"].tolist() == [1, 1, 1, 0]


def test_observation_boxes_are_described_by_name_and_unit():
    task = copy.deepcopy(TWO_ACTIONS)
    task["stages"]["b"]["units"] = {"q": "m", "v": "m/s"}
    env = TaskEnv(task)
    dimensions = env.metadata["observation_dimensions"]
    assert list(dimensions) == ["a", "b", "c"]
    assert dimensions["b"] == {"names": ("q",), "units": ("m",)}
    assert dimensions["c"] == {"names": ("r",), "units": ("",)}  # none declared
    for stage, entry in dimensions.items():  # one name and one unit per entry of the Box
        assert len(entry["names"]) == len(entry["units"]) == env.observation_space[stage].shape[0]
    assert env.metadata["action_dimensions"]["b"] == {"names": ("v", "w"), "units": ("m/s", "")}
    assert env.metadata["render_modes"] == [] and "observation_dimensions" not in TaskEnv.metadata
    _, info = env.reset(seed=0)
    assert info["dimensions"] == dimensions
    check_env(env, skip_render_check=True)


def test_the_pouring_boxes_carry_the_task_files_units():
    pytest.importorskip("tddp_pouring")
    from tddp_pouring.gymnasium_envs import make

    env = make("st5")
    x1 = env.metadata["observation_dimensions"]["x1"]
    assert x1 == {"names": ("rcv_x", "rcv_y", "h_g"), "units": ("m", "m", "m")}
    assert env.metadata["action_dimensions"]["x1"]["names"] == ("pour_x", "pour_z")
    env.close()
