"""The pouring suite as Gymnasium environments."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import tddp_pouring  # noqa: E402, F401  (registers the ids)
from tddp_pouring import gymnasium_envs  # noqa: E402


def test_every_variant_is_registered():
    for name in gymnasium_envs.VARIANTS:
        assert f"tddp_pouring/{name}-v0" in gymnasium.registry


def test_st5_passes_gymnasium_env_checker():
    env = gymnasium.make("tddp_pouring/St5-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.action_stages == ["x0", "x1"]
    env.close()


def test_the_skill_graph_passes_gymnasium_env_checker_and_carries_out_the_skill():
    env = gymnasium.make("tddp_pouring/St5Skills-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.action_stages == ["x0", "x1", "x2", "tip", "shake"]
    assert env.action_space["x2"] == gymnasium.spaces.Discrete(2)
    env.reset(seed=1)
    env.step(env.action_space.sample())
    env.step(env.action_space.sample())
    obs, _, terminated, _, info = env.step({"x2": 1})
    assert info.get("skill") == "shake" or "failure" in info
    if "failure" not in info:
        assert not terminated and obs["next_stage"] == env.unwrapped.action_stages.index("shake")
        obs, _, terminated, _, info = env.step(env.action_space.sample())
        assert terminated and "failure" not in info, info
        stages = env.unwrapped.stage_names
        seen = {s for s, flag in zip(stages, obs["observed"], strict=True) if flag}
        assert not seen & {"tip", "tip_x3", "tip_x4"}
    env.close()


def test_an_episode_is_two_steps_and_returns_the_papers_reward():
    env = gymnasium.make("tddp_pouring/St3-v0")
    obs, info = env.reset(seed=4)
    assert obs["next_stage"] == 0 and obs["observed"][0] == 1
    action = env.action_space.sample()
    _, reward, terminated, _, info = env.step(action)
    assert reward == 0.0 and not terminated  # x1 carries no reward
    _, reward, terminated, _, info = env.step(env.action_space.sample())
    assert terminated
    assert "failure" in info or reward == pytest.approx(sum(info["stage_rewards"].values()))
    # a_rcv − a_spill and the receiver penalty: St3's declared bounds (a shoved receiver
    # slides far, so the penalty can pass −1)
    assert -7.96 <= reward <= 0.55 + 1e-9
    env.close()


def test_unknown_variant_is_named():
    import tddp

    with pytest.raises(tddp.TddpError, match="no suite variant 'st9'"):
        gymnasium_envs.make("st9")


def test_environment_options_override_the_task():
    env = gymnasium_envs.make("st3", receiver_x_range=(0.6, 0.6))
    obs, _ = env.reset(seed=0)
    assert np.isclose(obs["x0"][0], 0.6, atol=1e-6)
    env.close()


def test_the_module_form_of_the_id_registers_the_suite_in_a_fresh_process():
    # Gymnasium 1.x loads no plugin entry points: the id names the module to import.
    import subprocess
    import sys

    code = (
        "import sys, gymnasium; assert 'tddp_pouring' not in sys.modules; "
        "env = gymnasium.make('tddp_pouring:tddp_pouring/St5-v0'); "
        "print(env.spec.id, env.unwrapped.action_stages)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["tddp_pouring/St5-v0", "['x0',", "'x1']"]
