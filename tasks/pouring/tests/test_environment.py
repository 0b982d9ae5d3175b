"""The ``pouring`` plugin: seeding, the environment protocol, stage shapes, action checks."""

from __future__ import annotations

import importlib.metadata
import re

import numpy as np
import pydantic
import pytest
import tddp

import tddp_pouring
from tddp_pouring import ACTION_NAMES, STAGE_DIMS, scene, simulate_pour, stages
from tddp_pouring.suite import task_file

from .conftest import OVER


def make(**options):
    return tddp.make("environment", {"plugin": "pouring", **options})


def test_entry_point_names_the_package():
    points = importlib.metadata.entry_points(group="tddp.plugins")
    assert any(p.name == "pouring" and p.value == "tddp_pouring" for p in points)


def test_same_seed_gives_identical_observations(episode, over):
    again = simulate_pour(0, *OVER, episode=episode)
    for stage, state in over.observations.items():
        assert np.array_equal(state, again.observations[stage]), stage
    assert np.array_equal(over.positions, again.positions)


def test_different_seeds_give_different_receiver_positions(episode):
    positions = np.array([episode.reset(seed)["x0"] for seed in range(6)])
    assert len({tuple(p) for p in positions}) == 6
    low, high = stages.RECEIVER_X_RANGE
    assert np.all((positions[:, 0] >= low) & (positions[:, 0] <= high))
    assert np.array_equal(episode.reset(3)["x0"], positions[3])


def test_environment_protocol():
    """St5 and St3 on fresh instances: stage keys, shapes, finiteness, and agreement."""
    observed = {}
    for decomposition in ("st5", "st3"):
        env = make(decomposition=decomposition)
        assert isinstance(env, tddp.Environment)
        dims = STAGE_DIMS[decomposition]
        first = env.reset(7)
        assert list(first) == ["x0"]
        second = env.step("x0", np.array([0.3]))
        assert list(second) == ["x1"]
        rest = env.step("x1", np.array([0.55, 0.4]))
        assert sorted(rest) == [s for s in sorted(dims) if s not in ("x0", "x1")]
        observed[decomposition] = {**first, **second, **rest}
        for stage, state in observed[decomposition].items():
            assert state.shape == (len(dims[stage]),), stage
            assert state.dtype == float and np.all(np.isfinite(state)), stage
        env.close()
    # same seed and actions on two fresh scenes: St3 is exactly St5 combined
    expected = stages.decompose(observed["st5"], "st3")
    for stage, state in observed["st3"].items():
        assert np.array_equal(state, expected[stage]), stage


def test_st4_and_st3_are_the_st5_stages_combined(over):
    x2, x4 = over.observations["x2"], over.observations["x4"]
    st4 = stages.decompose(over.observations, "st4")
    assert sorted(st4) == ["x0", "x1", "x2", "x3"]
    assert st4["x3"] == pytest.approx([x4[0] + x4[1]])
    st3 = stages.decompose(over.observations, "st3")
    penalty = -(x2[0] ** 2 + x2[1] ** 2 + x2[2] ** 2)
    assert st3["x2"] == pytest.approx([x4[0] + x4[1] + penalty])


def test_receiver_terms_pass_through_arctan(push):
    x2 = push.observations["x2"]
    assert x2[0] == pytest.approx(np.arctan(push.raw["d_rcv_x"]))
    assert x2[2] == pytest.approx(np.arctan(push.raw["v_rcv"]))


@pytest.mark.parametrize(
    ("stage", "action", "message"),
    [
        ("x0", [0.6], "x0.h_g = 0.6 is outside its bounds [0.05, 0.45]"),
        ("x0", [np.nan], "x0.h_g = nan is outside"),
        ("x0", [0.3, 0.1], "expected 1 value(s) (h_g)"),
    ],
)
def test_bad_actions_are_rejected(stage, action, message):
    env = make()
    env.reset(0)
    with pytest.raises(
        tddp.TddpError,
        match=re.escape(message),
    ):
        env.step(stage, action)


def test_bad_pouring_position_and_order_are_rejected():
    env = make()
    with pytest.raises(tddp.TddpError, match="out of order"):
        env.step("x0", [0.3])
    env.reset(0)
    with pytest.raises(tddp.TddpError, match="out of order; expected stage 'x0'"):
        env.step("x1", [0.0, 0.4])
    env.step("x0", [0.3])
    low, high = tddp.load_task(task_file("st5")).graph.stages["x1"].action_bounds[1]
    with pytest.raises(tddp.TddpError, match=rf"x1.pour_z = 0.1 is outside its bounds \[{low:g}"):
        env.step("x1", [0.6, 0.1])
    with pytest.raises(tddp.TddpError, match=r"x1.pour_x = 0 is outside its bounds \[0.2, 1.2\]"):
        env.step("x1", [0.0, 0.4])
    with pytest.raises(tddp.TddpError, match="takes no action"):
        env.step("x2", [])


def test_config_is_validated():
    with pytest.raises(pydantic.ValidationError, match="colour"):
        make(colour="red")
    with pytest.raises(pydantic.ValidationError, match="receiver_x_range"):
        make(receiver_x_range=(0.9, 0.5))


def test_result_without_recording_has_empty_histories():
    result = simulate_pour(2, *OVER, record=False)
    n = scene.N_BALLS
    assert result.classes.shape == (0, n) and result.positions.shape == (0, n, 3)
    assert result.qpos.shape[0] == 0 and len(result.times) == 0
    assert sorted(result.observations) == ["x0", "x1", "x2", "x3", "x4"]
    assert result.end_reason in {"poured", "spilled", "timeout", "empty"}


def test_module_constants_agree():
    assert tddp_pouring.STAGES == STAGE_DIMS["st5"]
    graph = tddp.load_task(task_file("st5")).graph
    for stage, names in ACTION_NAMES.items():
        assert graph.stages[stage].action_names == names
