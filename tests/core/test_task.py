"""The task surface: Python objects equal YAML, evaluation and planning in dict form."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tddp

EXAMPLE = Path(__file__).parents[2] / "examples" / "tasks" / "toy-chain.yaml"


def python_task() -> tddp.TaskSpec:
    return tddp.TaskSpec(
        name="toy-chain",
        stages={
            "start": tddp.Stage(state={"p": (-1.0, 1.0)}, action={"u": (-0.5, 0.5)}),
            "middle": tddp.Stage(state={"q": None}),
            "end": tddp.Stage(
                state={"r": None},
                reward={"plugin": "quadratic", "target": {"r": 0.3}, "weight": {"r": 1.0}},
            ),
        },
        processes=[
            tddp.Process(
                inputs=["start"],
                output="middle",
                model={"plugin": "linear", "A": [[1.0]], "B": [[1.0]], "noise": [[1.0e-3]]},
            ),
            tddp.Process(
                inputs=["middle"],
                output="end",
                model={"plugin": "linear", "A": [[2.0]], "c": [0.1], "noise": [[1.0e-4]]},
            ),
        ],
        evaluation=tddp.EvaluationSpec(kind="sum"),
        planner={"plugin": "random"},
        environment={
            "plugin": "simulated",
            "truth": {
                "middle": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]], "noise": [[1.0e-3]]}
            },
        },
    )


def test_python_task_equals_yaml_task_and_evaluates_identically():
    from_yaml = tddp.load_task(EXAMPLE)
    from_python = tddp.load_task(python_task())
    assert from_yaml.spec == from_python.spec
    assert from_yaml.hash == from_python.hash
    for p, u in [(0.2, 0.1), (-0.7, 0.5), (1.0, -0.5)]:
        a = from_yaml.evaluate("start", {"p": p}, {"start": {"u": u}})
        b = from_python.evaluate("start", {"p": p}, {"start": {"u": u}})
        assert a.value == b.value and a.gradient == b.gradient


def test_evaluate_reports_beliefs_expectations_and_gradient():
    task = tddp.load_task(EXAMPLE)
    result = task.evaluate("start", {"p": 0.2}, {"start": {"u": 0.1}})
    mean, cov = result.beliefs["end"]
    assert mean[0] == pytest.approx(2 * 0.3 + 0.1)
    assert cov[0, 0] == pytest.approx(4e-3 + 1e-4)
    assert result.expected["end"] == pytest.approx(-(0.4**2) - 4.1e-3)
    assert result.value == pytest.approx(result.expected["end"])
    assert result.gradient["start"]["u"] == pytest.approx(-2 * 0.4 * 2)


def test_evaluate_errors_are_clear():
    task = tddp.load_task(EXAMPLE)
    with pytest.raises(tddp.TddpError, match="expected dimensions \\['p'\\]; missing"):
        task.evaluate("start", {"x": 0.2}, {"start": {"u": 0.1}})
    with pytest.raises(tddp.TddpError, match="needs actions for \\['start'\\]"):
        task.evaluate("start", {"p": 0.2}, {})
    with pytest.raises(tddp.TddpError, match="no stage 'strat'.*did you mean 'start'"):
        task.evaluate("strat", {"p": 0.2}, {})


def test_plan_from_a_stage_without_remaining_actions_is_empty():
    task = tddp.load_task(EXAMPLE)
    plan = task.plan("middle", {"q": 0.3}, seed=0)
    assert plan.actions == {}
    assert plan.value == pytest.approx(-(0.4**2) - 1e-4)


def test_plan_for_an_unknown_stage_is_a_clear_error():
    task = tddp.load_task(EXAMPLE)
    with pytest.raises(tddp.TddpError, match="no stage 'ending'"):
        task.plan("ending", {"r": 0.0})


def test_random_planner_respects_bounds_and_improves_on_its_samples():
    task = tddp.load_task(EXAMPLE)
    plan = task.plan("start", {"p": 0.2}, seed=3)
    assert -0.5 <= plan.actions["start"]["u"] <= 0.5
    # optimum: 2(p+u)+0.1 = 0.3 -> u = -0.1
    assert plan.actions["start"]["u"] == pytest.approx(-0.1, abs=0.05)


def test_task_hash_changes_with_the_definition():
    a = tddp.load_task(python_task())
    spec = python_task().model_copy(update={"name": "other"})
    assert tddp.load_task(spec).hash != a.hash


def test_simulated_environment_is_seeded_and_checks_actions():
    task = tddp.load_task(EXAMPLE)
    env = task.environment()
    first = env.reset(5)
    assert set(first) == {"start"} and -1 <= first["start"][0] <= 1
    assert np.array_equal(env.reset(5)["start"], first["start"])
    assert not np.array_equal(env.reset(6)["start"], first["start"])
    env.reset(5)
    with pytest.raises(tddp.TddpError, match=r"start.u = 0.9 is outside its bounds \[-0.5, 0.5\]"):
        env.step("start", [0.9])
    observed = env.step("start", [0.1])
    assert set(observed) == {"middle", "end"}
    expected_middle = first["start"][0] + 0.1
    assert observed["middle"][0] == pytest.approx(expected_middle, abs=0.2)
    assert observed["end"][0] == pytest.approx(2 * observed["middle"][0] + 0.1, abs=0.05)
    with pytest.raises(tddp.TddpError, match="already acted"):
        env.step("start", [0.1])


def test_simulated_environment_refuses_learned_models_without_truth():
    spec = python_task().model_dump(by_alias=True)
    spec["processes"][0]["model"] = {"plugin": "lwr"}
    spec["environment"] = {"plugin": "simulated"}
    task = tddp.load_task(spec)
    with pytest.raises(ValueError, match="give its truth under environment.truth.middle"):
        task.environment()
