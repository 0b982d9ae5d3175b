"""The bundled task files, the suite, and an end-to-end learning run of St5."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import tddp
from tddp.core import suites

from tddp_pouring import stages

TASKS = Path(__file__).parents[1]


@pytest.mark.parametrize("name", ["st5", "st4", "st3"])
def test_task_files_validate_and_match_the_environment(name):
    task = tddp.load_task(TASKS / f"{name}.yaml")
    env = task.environment()
    try:
        first = env.reset(0)
        assert set(first) == {"x0"}
        assert env.stage_dims[name] == {
            s: task.graph.stages[s].context.state_names for s in task.graph.order
        }
    finally:
        env.close()


@pytest.mark.parametrize("name", ["st5", "st4", "st3"])
def test_every_state_has_declared_bounds_holding_the_observed_states(name, over, beside, push):
    """The task files declare each state's known range (LWR scales inputs by them)."""
    task = tddp.load_task(TASKS / f"{name}.yaml")
    for result in (over, beside, push):
        observed = stages.decompose(result.observations, name)
        for stage in task.graph.order:
            bounds = task.graph.stages[stage].context.state_bounds
            assert np.all(np.isfinite(bounds)) and np.all(bounds[:, 0] < bounds[:, 1]), stage
            state = observed[stage]
            inside = (bounds[:, 0] - 1e-9 <= state) & (state <= bounds[:, 1] + 1e-9)  # round-off
            assert np.all(inside), (stage, state)


def test_suite_lists_every_variant_and_each_loads():
    assert "pouring" in suites.suites()
    variants = suites.variants("pouring")
    assert set(variants) == {
        "st5",
        "st4",
        "st3",
        "st5-less-bouncy",
        "st5-wide",
        "st5-narrow",
        "st5-skills",
        "st5-skills-rough",
    }
    materials = set()
    for task in variants.values():
        loaded = tddp.load_task(task)
        materials.add(loaded.spec.environment.get("material", "bouncy"))
    assert materials == {"bouncy", "less_bouncy", "rough"}


def test_unknown_suite_suggests_a_close_name():
    with pytest.raises(tddp.PluginError, match="did you mean 'pouring'"):
        suites.variants("poring")


def test_st5_learns_online_end_to_end_and_resumes(tmp_path):
    """README's main job, seeded: on-line learning of St5 with LWR and gd, then a resume.

    No improvement is asserted: with absolute pouring positions, 40 episodes do not learn
    the pour (measured, seed 0: first 10 episodes average −0.04, last 10 +0.01, 3 of those
    above 0.05), and which episodes shove the receiver is chaotic."""
    task = tddp.load_task(TASKS / "st5.yaml")
    database = tmp_path / "st5.sqlite"
    result = tddp.learn(task, 12, database, seed=0, progress=False)
    rewards = np.array(result.rewards)
    assert len(rewards) == 12 and result.skipped == 0
    # St5's total reward: a_rcv − a_spill in [−0.55, 0.55] plus x2's penalty (3 arctan² terms)
    assert np.all(np.isfinite(rewards)) and np.all((-7.96 <= rewards) & (rewards <= 0.55))
    again = tddp.learn(task, 12, database, seed=0, progress=False)
    assert again.skipped == 12 and not again.episodes
