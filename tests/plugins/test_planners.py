"""The planner plugins: gd and cma options, local maxima, empty plans, errors, noise."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import chain_task

import tddp
from tddp.core.registry import register
from tddp.plugins.models.linear import LinearModel

WIDE, NARROW = 0.5, 0.03  # the local maximum at 0 is wide, the global one at 0.8 narrow


def bimodal(x):
    x = x[:, 0]
    return 0.5 * np.exp(-0.5 * (x / WIDE) ** 2) + np.exp(-0.5 * ((x - 0.8) / NARROW) ** 2)


def two_maxima_task(planner=None):
    return tddp.load_task(
        {
            "name": "two-maxima",
            "stages": {
                "start": {"state": {"p": [-1, 1]}, "action": {"u": [-1, 1]}},
                "end": {"state": {"p": None}, "reward": {"plugin": "function", "f": bimodal}},
            },
            "processes": [
                {
                    "from": ["start"],
                    "to": "end",
                    "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]},
                }
            ],
            "planner": planner or {"plugin": "gd"},
        }
    )


class Store:
    """An in-memory stand-in with the three Database methods the planners read."""

    def __init__(self, episodes):
        self.episodes = episodes  # [(total reward, {stage: (state, action)})]

    def best_episodes(self, k, min_reward=None):
        order = sorted(range(len(self.episodes)), key=lambda i: -self.episodes[i][0])
        rows = [
            type("Row", (), {"id": i, "total_reward": self.episodes[i][0]})()
            for i in order
            if min_reward is None or self.episodes[i][0] >= min_reward
        ]
        return rows[:k]

    def observations(self, episode):
        Observation = type("Observation", (), {})
        out = {}
        for stage, (state, action) in self.episodes[episode][1].items():
            obs = Observation()
            obs.state = np.asarray(state, float)
            obs.action = None if action is None else np.asarray(action, float)
            out[stage] = obs
        return out

    def actions_from(self, episode, stages):
        recorded = self.observations(episode)
        return {
            s: recorded[s].action
            for s in stages
            if s in recorded and recorded[s].action is not None
        }


#: One past episode near the global maximum and one at the local one.
PAST = Store(
    [
        (0.9, {"start": ([0.0], [0.78]), "end": ([0.78], None)}),
        (0.5, {"start": ([0.0], [0.05]), "end": ([0.05], None)}),
    ]
)
SEEDS = range(5)
WEAK = {"criteria": ["evaluation"], "references": False, "database_init": False, "init_samples": 2}


def found_global(planner_block, database, seeds=SEEDS):
    task = two_maxima_task()
    hits = 0
    for seed in seeds:
        plan = task.plan(
            "start", {"p": 0.0}, database=database, seed=seed, planner=task.planner(planner_block)
        )
        hits += abs(plan.actions["start"]["u"] - 0.8) < 0.01
    return hits


def test_single_criterion_without_references_stays_in_the_local_maximum():
    assert found_global({"plugin": "gd", **WEAK}, PAST) <= 1


def test_database_initial_guess_finds_the_global_maximum():
    block = {"plugin": "gd", **WEAK, "database_init": True}
    assert found_global(block, PAST) == len(SEEDS)


def test_references_from_the_database_find_the_global_maximum():
    block = {"plugin": "gd", **WEAK, "references": True, "criteria": ["ref", "evaluation"]}
    assert found_global(block, PAST) == len(SEEDS)


def test_cma_with_database_start_finds_the_global_maximum():
    assert found_global({"plugin": "cma", "sigma": 0.05}, PAST) == len(SEEDS)


def test_gd_reads_the_real_database(tmp_path):
    task = two_maxima_task()
    with tddp.Database(tmp_path / "runs.sqlite", task.name) as database:
        episode = database.begin_episode(0, seed=0)
        database.record_observation(episode, "start", [0.0], action=[0.78])
        database.record_observation(episode, "end", [0.78], reward=0.9)
        database.finish_episode(episode, "done", total_reward=0.9)
        for block in (
            {"plugin": "gd", **WEAK, "database_init": True},
            {"plugin": "gd", **WEAK, "references": True, "criteria": ["ref", "evaluation"]},
        ):
            plan = task.plan(
                "start", {"p": 0.0}, database=database, seed=0, planner=task.planner(block)
            )
            assert plan.actions["start"]["u"] == pytest.approx(0.8, abs=0.01)


@pytest.mark.parametrize("name", ["gd", "cma", "ilqr", "random"])
def test_no_remaining_actions_gives_an_empty_plan(name):
    task = tddp.load_task(chain_task(seed=0, n_stages=4))
    last = task.stages[-1]
    planner = task.planner({"plugin": name})
    plan = task.plan(last, [0.0] * task.graph.stages[last].dim, planner=planner)
    assert plan.actions == {} and plan.vector.shape == (0,)
    # Asked directly, the planners agree.
    problem = task.problem(last, task.belief(last, [0.0] * task.graph.stages[last].dim))
    if name != "random":
        direct = planner.plan(problem, None, np.random.default_rng(0))
        assert direct.actions == {} and direct.value == plan.value


@pytest.mark.parametrize("name", ["gd", "cma", "ilqr"])
def test_unknown_stage_is_a_clear_error(name):
    task = tddp.load_task(chain_task(seed=0, n_stages=4))
    with pytest.raises(tddp.TddpError, match=r"no stage 's9'.*did you mean"):
        task.plan("s9", [0.0], planner=task.planner({"plugin": name}))


class UnreadyLinear(LinearModel):
    @property
    def ready(self):
        return False


register("model", "test-unready-linear", UnreadyLinear)


@pytest.mark.parametrize("name", ["gd", "cma", "ilqr"])
def test_models_that_cannot_predict_give_a_random_plan(name):
    spec = chain_task(seed=0, n_stages=3)
    spec["processes"][0]["model"]["plugin"] = "test-unready-linear"
    task = tddp.load_task(spec)
    plan = task.plan(
        "s0", [0.0] * task.graph.stages["s0"].dim, seed=0, planner=task.planner({"plugin": name})
    )
    assert plan.random and np.isnan(plan.value)
    problem = task.problem("s0", task.belief("s0", [0.0] * task.graph.stages["s0"].dim))
    assert np.all(plan.vector >= problem.bounds[:, 0])
    assert np.all(plan.vector <= problem.bounds[:, 1])


def test_exploration_noise_scales_with_reward_variance_and_stays_in_bounds():
    task = tddp.load_task(chain_task(seed=2, n_stages=4, noise=0.05))
    state = [0.0] * task.graph.stages["s0"].dim
    quiet = task.plan("s0", state, seed=3, planner=task.planner({"plugin": "gd"}))
    assert "noise" not in quiet.info
    noisy = task.plan(
        "s0",
        state,
        seed=3,
        planner=task.planner({"plugin": "gd", "noise": True, "noise_coefficient": 0.5}),
    )
    info = noisy.info
    assert info["noise_scale"] > 0
    problem = task.problem("s0", task.belief("s0", state))
    variance = sum(
        float(v[0])
        for v in problem.evaluate(np.array([info["planned"]]), gradient=False).variance.values()
    )
    assert info["noise_scale"] == pytest.approx(min(0.5 * np.sqrt(variance), 1.0))
    np.testing.assert_allclose(noisy.vector, problem.clip(np.add(info["planned"], info["noise"])))
    assert not np.allclose(noisy.vector, info["planned"])
    assert np.all(noisy.vector >= problem.bounds[:, 0])
    assert np.all(noisy.vector <= problem.bounds[:, 1])
    capped = task.plan(
        "s0",
        state,
        seed=3,
        planner=task.planner(
            {"plugin": "gd", "noise": True, "noise_coefficient": 100.0, "noise_cap": 0.01}
        ),
    )
    assert capped.info["noise_scale"] == pytest.approx(0.01)


@pytest.mark.parametrize("block", [{"plugin": "gd"}, {"plugin": "cma"}])
def test_same_seed_same_plan(block):
    task = tddp.load_task(chain_task(seed=1, n_stages=5))
    state = [0.2] * task.graph.stages["s0"].dim
    one = task.plan("s0", state, seed=11, planner=task.planner(block))
    two = task.plan("s0", state, seed=11, planner=task.planner(block))
    np.testing.assert_array_equal(one.vector, two.vector)


def test_cma_population_and_budget():
    task = tddp.load_task(chain_task(seed=1, n_stages=5))
    state = [0.2] * task.graph.stages["s0"].dim
    plan = task.plan(
        "s0", state, seed=0, planner=task.planner({"plugin": "cma", "population": 7, "budget": 70})
    )
    assert plan.info["evaluations"] == 70 and plan.iterations == 10
    assert not plan.info["from_database"]
    assert plan.planner == "cma"


@pytest.mark.parametrize(
    "block,match",
    [
        ({"plugin": "gd", "criteria": ["sum", "ref"]}, "last criterion"),
        ({"plugin": "gd", "criteria": ["best"]}, "criteria"),
        ({"plugin": "gd", "stepsize": 0.1}, "stepsize"),
        ({"plugin": "cma", "budget": 0}, "budget"),
    ],
)
def test_bad_planner_options_are_located_errors(block, match):
    spec = chain_task(seed=0, n_stages=3)
    spec["planner"] = block
    with pytest.raises(tddp.ValidationError, match=match):
        tddp.load_task(spec)


def test_gd_plan_records_what_it_did():
    task = tddp.load_task(chain_task(seed=3, n_stages=5))
    plan = task.plan("s0", [0.0] * task.graph.stages["s0"].dim, seed=0)
    planner = task.planner({"plugin": "gd"})
    plan = task.plan("s0", [0.0] * task.graph.stages["s0"].dim, seed=0, planner=planner)
    assert plan.planner == "gd" and plan.iterations > 0
    assert [h["criterion"] for h in plan.info["history"]] == ["ref", "ref"] + ["evaluation"] * 3
    light = task.plan(
        "s0",
        [0.0] * task.graph.stages["s0"].dim,
        seed=0,
        planner=task.planner({"plugin": "gd", "references": False}),
    )
    assert [h["criterion"] for h in light.info["history"]] == ["evaluation"] * 3
    # The references persist in the planner between plans.
    assert set(planner.search.points) >= set(task.stages)
