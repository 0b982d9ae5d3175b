"""The shaking skill beside tipping, and the skill-graph decomposition (select at x2)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tddp
import yaml

from tddp_pouring import PouringEpisode, stages

from .conftest import OVER

TASKS = Path(__file__).parents[1]
SHAKE = (0.8, 0.1, 1.2)  # strokes of 0.1 m at 0.8 m/s, 69 deg from vertical towards +x


@pytest.fixture(scope="module")
def shaken():
    """Seed 0 over the receiver (conftest OVER), shaken mostly horizontally; recorded."""
    episode = PouringEpisode(record=True)
    episode.reset(0)
    episode.grasp(OVER[0])
    x2 = episode.move(*OVER[1:])
    out = episode.shake(*SHAKE)
    return episode, x2, out, episode.result()


def test_a_shaking_pour_moves_balls_into_the_receiver(shaken):
    _, x2, out, result = shaken
    assert set(x2) == {"x2"} and set(out) == {"x3", "x4"}
    assert result.end_reason == "poured"  # flow control stopped at 0.3 received
    assert result.counts["rcv"] * stages.AMOUNT_PER_BALL >= 0.3
    assert result.counts["spill"] < 5 and result.tunnelled == 0
    np.testing.assert_allclose(result.actions["shake"], SHAKE)


def test_the_source_really_oscillates_along_the_shaking_axis(shaken):
    episode, _, _, result = shaken
    physics = episode.physics
    start, end = result.phases["flow_control"], result.phases["return"]
    x = result.qpos[start:end, physics._slide_x]
    z = result.qpos[start:end, physics._slide_z]
    # the commanded swing is 0.093 m in x and 0.036 m in z; the position servos follow
    # strokes of 0.125 s only partly (measured: 0.041 m in x, 0.030 m in z), but they
    # follow them, reversing many times
    assert 0.02 <= np.ptp(x) <= 0.1 and 0.015 <= np.ptp(z) <= 0.04
    moving = np.diff(x)[np.abs(np.diff(x)) > 1e-4]
    reversals = np.sum(np.diff(np.sign(moving)) != 0)
    assert reversals >= 20


def test_the_shaking_parameters_change_the_outcome(shaken):
    _, _, out, _ = shaken
    episode = PouringEpisode(record=False)
    episode.reset(0)
    episode.grasp(OVER[0])
    episode.move(*OVER[1:])
    vertical = episode.shake(0.7, 0.05, 0.0)
    assert not np.array_equal(vertical["x3"], out["x3"])


def test_tipping_without_parameters_is_the_plain_pour(over):
    episode = PouringEpisode(record=False)
    episode.reset(0)
    episode.grasp(OVER[0])
    observed = episode.move(*OVER[1:]) | episode.tip()
    for stage in ("x2", "x3", "x4"):
        np.testing.assert_array_equal(observed[stage], over.observations[stage])


@pytest.mark.parametrize(
    "skill, values, message",
    [
        ("shake", (0.6, 0.07, 0.0), r"shake_speed = 0.6 is outside its bounds \[0.7, 0.9\]"),
        ("shake", (0.8, 0.2, 0.0), r"shake_amp = 0.2 is outside its bounds \[0.05, 0.1\]"),
        ("shake", (0.8, 0.07, 2.0), r"shake_angle = 2 is outside its bounds \[-1.5708, 1.5708\]"),
        ("shake", (math.nan, 0.07, 0.0), r"shake_speed = nan is outside"),
        ("tip", (0.03, 0.004), r"dtheta1 = 0.03 is outside its bounds \[0.01, 0.02\]"),
        ("tip", (0.015, 0.001), r"dtheta2 = 0.001 is outside its bounds \[0.002, 0.005\]"),
    ],
)
def test_skill_parameters_are_bounds_checked(episode, skill, values, message):
    episode.reset(0)
    episode.grasp(OVER[0])
    episode.move(*OVER[1:])
    with pytest.raises(ValueError, match=message):
        getattr(episode, skill)(*values)
    assert episode.stage == "x2"  # nothing ran; the episode can still take a valid skill


def test_a_skill_before_the_move_is_refused(episode):
    episode.reset(0)
    with pytest.raises(ValueError, match=r"shake\(\) called out of order"):
        episode.shake(*SHAKE)


def environment():
    return tddp.load_task(TASKS / "st5-skills.yaml").environment()


def test_the_skill_graph_environment_runs_each_skill():
    env = environment()
    task = env.task
    try:
        for skill, params in (("tip", [0.014, 0.004]), ("shake", list(SHAKE))):
            assert set(env.reset(0)) == {"x0"}
            assert set(env.step("x0", [OVER[0]])) == {"x1"}
            assert set(env.step("x1", list(OVER[1:]))) == {"x2"}
            first = env.select("x2", skill)
            assert set(first) == {skill}
            out = env.step(skill, params)
            assert set(out) == {f"{skill}_x3", f"{skill}_x4"}
            for stage, state in out.items():  # observed states inside the declared bounds
                bounds = task.graph.stages[stage].context.state_bounds
                assert np.all((bounds[:, 0] <= state) & (state <= bounds[:, 1])), stage
            # both pour into the receiver at these actions (one chaotic episode: on scene
            # v1 both filled it, >= 0.3; on v2 one received 0.121)
            assert out[f"{skill}_x4"][0] >= 0.1
    finally:
        env.close()


def test_the_skill_graph_environment_rejects_bad_calls():
    env = environment()
    try:
        env.reset(0)
        with pytest.raises(tddp.TddpError, match=r"select\('x2'\) out of order"):
            env.select("x2", "tip")
        env.step("x0", [OVER[0]])
        env.step("x1", list(OVER[1:]))
        with pytest.raises(tddp.TddpError, match="selects one of tip, shake, got 'stir'"):
            env.select("x2", "stir")
        with pytest.raises(tddp.TddpError, match="x1' selects no skill; x2 does"):
            env.select("x1", "tip")
        with pytest.raises(tddp.TddpError, match=r"step\('tip'\) out of order"):
            env.step("tip", [0.014, 0.004])
        env.select("x2", "shake")
        with pytest.raises(tddp.TddpError, match=r"shake.shake_speed = 1 is outside"):
            env.step("shake", [1.0, 0.07, 0.0])
    finally:
        env.close()
    plain = tddp.load_task(TASKS / "st5.yaml").environment()
    try:
        with pytest.raises(tddp.TddpError, match="no stage selects a skill"):
            plain.select("x2", "tip")
    finally:
        plain.close()


def test_the_skill_graph_learns_online_with_both_skills(tmp_path):
    """Two seeded episodes of on-line learning: the runner selects a skill at x2 and
    records it. (No learning is claimed from two episodes.)"""
    task = tddp.load_task(TASKS / "st5-skills.yaml")
    database = tmp_path / "skills.sqlite"
    result = tddp.learn(task, 2, database, seed=0, progress=False)
    assert len(result.rewards) == 2 and result.skipped == 0
    assert np.all(np.isfinite(result.rewards))
    store = tddp.Database(database, readonly=True)
    try:
        for row in store.episodes():
            kind, taken = store.branches(row.id)["x2"]
            assert kind == "selection" and len(taken) == 1 and taken[0] in {"tip", "shake"}
            # the chosen skill's stages were observed, the other's were not
            observed = set(store.observations(row.id))
            other = "shake" if taken[0] == "tip" else "tip"
            assert f"{taken[0]}_x4" in observed and f"{other}_x4" not in observed
    finally:
        store.close()


@pytest.mark.parametrize("skill", ["tip", "shake"])
def test_one_skill_baselines_run_only_their_skill(skill):
    task = tddp.load_task(TASKS / f"st5-{skill}.yaml")
    assert task.graph.branchings["x2"].branches == (skill,)
    env = task.environment()
    try:
        env.reset(1)
        env.step("x0", [OVER[0]])
        x2 = env.step("x1", [float(env.episode.result_state("x0")[0]) - 0.17, OVER[2]])
        assert set(env.select("x2", skill)) == {skill}
        np.testing.assert_array_equal(env.episode.result_state("x2"), x2["x2"])
        params = stages.SKILL_ACTION_BOUNDS[skill].mean(axis=1)
        assert set(env.step(skill, params)) == {f"{skill}_x3", f"{skill}_x4"}
    finally:
        env.close()


def test_a_selection_of_an_unknown_skill_is_refused_by_the_environment():
    spec = yaml.safe_load((TASKS / "st5-skills.yaml").read_text())
    spec["stages"]["x2"]["select"] = ["tip", "stir"]
    spec["stages"]["stir"] = spec["stages"].pop("shake")
    for process in spec["processes"]:
        process["to"] = "stir" if process["to"] == "shake" else process["to"]
        process["from"] = ["stir" if s == "shake" else s for s in process["from"]]
    with pytest.raises(ValueError, match="'x2' must select skills among tip, shake"):
        tddp.load_task(spec).environment()


def test_the_skill_experiment_file_is_valid():
    from tddp.experiments import load_experiment

    experiment = load_experiment(TASKS / "experiments" / "skills.yaml")
    names = {c.name: c for c in experiment.conditions}
    assert set(names) == {"Select", "Always-tip", "Always-shake"}
    assert experiment.spec.trials == 10 and experiment.spec.online.episodes == 100
    offered = {n: c.task["stages"]["x2"]["select"] for n, c in names.items()}
    assert offered == {"Select": ["tip", "shake"], "Always-tip": ["tip"], "Always-shake": ["shake"]}
    for condition in names.values():  # every condition runs the variant where the choice matters
        environment = condition.task["environment"]
        assert (environment["material"], environment["source"]) == ("rough", "narrow_mouth")
