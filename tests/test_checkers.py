"""check_environment and check_planner: run over every shipped plugin, and made to fail."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import chain_task

import tddp
from tddp.core import registry
from tddp.testing import check_environment, check_planner

ROOT = Path(__file__).parents[1]


def shipped(kind: str):
    """tddp's own plugins and installed entry points' (not the throw-away ones other test
    modules register)."""
    entries = registry.entries(kind)
    return [
        pytest.param(e, id=e.name) for e in entries if e.origin.startswith(("tddp.", "entry point"))
    ]


def _pouring_task() -> Path:
    package = importlib.import_module("tddp_pouring")
    return Path(package.__file__).parent / "tasks" / "st3.yaml"


#: A task each environment plugin runs in (its own environment block).
ENVIRONMENT_TASKS = {
    "simulated": lambda: ROOT / "examples" / "tasks" / "toy-chain.yaml",
    "pouring": _pouring_task,
}


@pytest.mark.parametrize("entry", shipped("environment"))
def test_check_environment_passes_on_every_shipped_environment(entry):
    assert entry.name in ENVIRONMENT_TASKS, (
        f"environment plugin {entry.name!r} ({entry.origin}) has no example task; add one "
        f"to ENVIRONMENT_TASKS in {__file__}"
    )
    task = tddp.load_task(ENVIRONMENT_TASKS[entry.name]())
    assert task.spec.environment["plugin"] == entry.name
    report = check_environment(task)
    assert report.stages == task.graph.order
    assert "deterministic for a seed" in report.checks and "bad actions refused" in report.checks


@pytest.mark.parametrize("entry", shipped("planner"))
def test_check_planner_passes_on_every_shipped_planner(entry):
    task = tddp.load_task(chain_task(seed=2, n_stages=4))
    stage = task.stages[0]
    state = [0.1] * task.graph.stages[stage].dim
    report = check_planner(task, {"plugin": entry.name}, stage, state, seed=3)
    assert set(report.actions) == set(task.graph.action_stages(stage))
    model_free = getattr(entry.factory, "model_free", False)
    assert np.isfinite(report.value) != model_free
    assert ("finite value" in report.checks) != model_free


# -- the checkers must fail on broken plugins --------------------------------------------


class Drifting(tddp.Environment):
    """Observes the start from a generator that is never reseeded."""

    def __init__(self, config, task=None):
        super().__init__(config, task)
        self.rng = np.random.default_rng()
        self.count = 0

    def reset(self, seed):
        return {"start": self.rng.uniform(-1, 1, 1)}

    def step(self, stage, action):
        action = np.asarray(action, float)
        if action.shape != (1,) or not np.all(np.isfinite(action)):
            raise tddp.TddpError("bad action")
        return {"middle": action * 2, "end": action * 3}


class Careless(Drifting):
    """Reseeded, but indexes into a bad action instead of refusing it."""

    def reset(self, seed):
        return {"start": np.array([0.1 * (seed % 7)])}

    def step(self, stage, action):
        gains = [1.0]  # one per action dimension: a longer action indexes past it
        return {"middle": action[:1] * gains[action.size - 1], "end": np.ones(1)}


class WrongShape(Careless):
    def step(self, stage, action):
        return {"middle": np.zeros(2), "end": np.ones(1)}


registry.register("environment", "test-drifting", Drifting)
registry.register("environment", "test-careless", Careless)
registry.register("environment", "test-wrong-shape", WrongShape)


def _toy(environment: str):
    spec = yaml.safe_load((ROOT / "examples" / "tasks" / "toy-chain.yaml").read_text())
    return tddp.load_task({**spec, "environment": {"plugin": environment}})


@pytest.mark.parametrize(
    "name, message",
    [
        ("test-drifting", "different states of 'start'"),
        ("test-careless", "raised IndexError"),
        ("test-wrong-shape", r"2 values for stage 'middle', which has 1"),
    ],
)
def test_check_environment_fails_on_broken_environments(name, message):
    with pytest.raises(AssertionError, match=message):
        check_environment(_toy(name))


class OutOfBounds(tddp.Planner):
    def plan(self, problem, database, rng):
        return problem.to_plan(problem.bounds[:, 1] + 1.0, 0.0)


class Unseeded(tddp.Planner):
    def plan(self, problem, database, rng):
        flat = np.random.default_rng().uniform(problem.bounds[:, 0], problem.bounds[:, 1])
        return problem.to_plan(flat, problem.evaluate(flat[None], gradient=False).value[0])


registry.register("planner", "test-out-of-bounds", OutOfBounds)
registry.register("planner", "test-unseeded", Unseeded)


@pytest.mark.parametrize(
    "name, message",
    [("test-out-of-bounds", "leave their bounds"), ("test-unseeded", "two plans with seed 0")],
)
def test_check_planner_fails_on_broken_planners(name, message):
    task = tddp.load_task(chain_task(seed=2, n_stages=4))
    stage = task.stages[0]
    with pytest.raises(AssertionError, match=message):
        check_planner(task, {"plugin": name}, stage, [0.1] * task.graph.stages[stage].dim)
