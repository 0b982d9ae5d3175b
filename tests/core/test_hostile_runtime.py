"""Runtime faults: a model, reward, planner or environment plugin that raises or returns
something unusable during an episode fails that episode (with the plugin's kind, name,
stage and message); the run goes on, stops cleanly after ``max_failures`` failures in a
row, and the database stays consistent."""

from __future__ import annotations

import weakref

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import Field

import tddp
from tddp.core.errors import PluginFault
from tddp.plugins.environments.simulated import SimulatedEnvironment

# What a faulty plugin does instead of its work.
FAULTS = ("raise", "none", "scalar", "string", "shape", "nan")


# Weak references to the batches that did not fit (the "memory" fault), to see them freed.
BATCHES: list[weakref.ref] = []


def faulty(fault: str, good):
    """The value (or exception) of ``fault``, for a call whose good answer is ``good``."""
    if fault == "raise":
        raise RuntimeError("the plugin broke")
    if fault == "memory":  # what numpy raises for an array too large to allocate
        assert all(ref() is None for ref in BATCHES), "the last batch that did not fit lives on"
        batch = np.ones(1000)  # stands for the part of the batch that was allocated
        BATCHES.append(weakref.ref(batch))
        raise MemoryError("Unable to allocate 7.60 GiB for an array with shape (100000, 101, 101)")
    if fault == "nan":  # the good answer's shape, every number NaN
        if isinstance(good, dict):
            return {key: np.full_like(np.asarray(v, float), np.nan) for key, v in good.items()}
        return np.full_like(np.asarray(good, float), np.nan)
    return {"none": None, "scalar": 1.5, "string": "oops", "shape": np.zeros((3, 7))}[fault]


class Trigger:
    """Fails from call ``after`` on (0: always), so that some episodes succeed first."""

    def __init__(self, fault: str | None, after: int = 0):
        self.fault, self.after, self.calls = fault, after, 0

    def fires(self) -> bool:
        self.calls += 1
        return self.fault is not None and self.calls > self.after

    def __call__(self, good):
        return faulty(self.fault, good) if self.fires() else good


TRIGGERS: dict[str, Trigger] = {}


@tddp.planner("fault-planner")
class FaultPlanner(tddp.Planner):
    """The random planner, failing as ``TRIGGERS['planner']`` says."""

    def plan(self, problem, database, rng):
        candidates = problem.random(rng, 4)
        result = problem.evaluate(candidates, gradient=False)
        good = problem.to_plan(candidates[0], result.value[0], planner="fault-planner")
        trigger = TRIGGERS["planner"]
        if not trigger.fires():
            return good
        fault = trigger.fault
        if fault in ("shape", "nan"):  # a Plan, with an action of 7 values or a NaN one
            good.actions = {"start": np.zeros(7) if fault == "shape" else np.array([np.nan])}
            return good
        return faulty(fault, None)


@tddp.environment("fault-environment")
class FaultEnvironment(SimulatedEnvironment):
    """The simulated environment, its ``step`` failing as ``TRIGGERS['environment']`` says."""

    class Config(SimulatedEnvironment.Config):
        at: str = Field(default="step", description="reset or step.")

    def reset(self, seed):
        good = super().reset(seed)
        return TRIGGERS["environment"](good) if self.config.at == "reset" else good

    def step(self, stage, action):
        good = super().step(stage, action)
        return TRIGGERS["environment"](good) if self.config.at == "step" else good


def model_f(x, a):
    return TRIGGERS["model"](0.5 * x + a)


def reward_f(x):
    return TRIGGERS["reward"](-((x[:, 0] - 0.3) ** 2))


def task_of(planner: str = "random", at: str = "step") -> tddp.Task:
    return tddp.load_task(
        {
            "name": "faults",
            "stages": {
                "start": {"state": {"p": [-1.0, 1.0]}, "action": {"u": [-1.0, 1.0]}},
                "end": {"state": {"r": None}, "reward": {"plugin": "function", "f": reward_f}},
            },
            "processes": [
                {"from": ["start"], "to": "end", "model": {"plugin": "function", "f": model_f}}
            ],
            "planner": {"plugin": planner, **({"samples": 4} if planner == "random" else {})},
            "environment": {
                "plugin": "fault-environment",
                "at": at,
                "truth": {"end": {"plugin": "linear", "A": [[0.5]], "B": [[1.0]]}},
            },
        }
    )


def arm(kind: str | None, fault: str | None, after: int = 0) -> None:
    for name in ("model", "reward", "planner", "environment"):
        TRIGGERS[name] = Trigger(fault if name == kind else None, after)


PLUGIN = {"model": "function", "reward": "function", "planner": "fault-planner"}


def run(kind, fault, tmp_path, episodes=4, after=0, at="step", **options):
    arm(kind, fault, after)
    task = task_of("fault-planner" if kind == "planner" else "random", at=at)
    return tddp.learn(task, episodes, tmp_path / "run.sqlite", progress=False, **options)


# The (kind, fault) pairs that make the plugin's answer unusable: a model or reward
# returning NaN is an answer the planner can rank (J = NaN), not a fault, so those are
# covered by the environment's non-finite check and the reward's finite check instead.
CASES = [
    (kind, fault)
    for kind in ("model", "reward", "planner", "environment")
    for fault in FAULTS
    if not (kind == "model" and fault == "nan")
]


@pytest.mark.parametrize(("kind", "fault"), CASES)
def test_a_faulty_plugin_fails_episodes_and_the_run_goes_on(kind, fault, tmp_path):
    # Two good episodes (a model is called many times per plan, so the model's trigger
    # counts calls, not episodes: it fails from its first call on).
    after = {"model": 0, "reward": 0, "planner": 2, "environment": 2}[kind]
    result = run(kind, fault, tmp_path, episodes=5, after=after)
    statuses = [e.status for e in result.episodes]
    assert len(statuses) == 5
    assert statuses[after:] == ["failed"] * (5 - after)
    assert statuses[:after] == ["done"] * after
    reasons = [e.reason for e in result.episodes if e.status == "failed"]
    if kind in PLUGIN:
        assert all(f"{kind} plugin {PLUGIN[kind]!r}" in r for r in reasons), reasons
    else:
        assert all("step(start)" in r or "environment" in r for r in reasons), reasons
    assert all("start" in r or "end" in r for r in reasons), reasons
    with tddp.Database(tmp_path / "run.sqlite", readonly=True) as db:
        assert db.integrity_check() == "ok"
        rows = db.episodes()
        assert [r.status for r in rows] == statuses
        assert all(r.total_reward is not None for r in rows if r.status == "done")
        assert [r.reason for r in rows if r.status == "failed"] == reasons


def test_the_reason_names_the_plugin_the_stage_and_the_message(tmp_path):
    result = run("model", "raise", tmp_path, episodes=1)
    (episode,) = result.episodes
    assert episode.reason == (
        "model plugin 'function' at process start->end: RuntimeError: the plugin broke"
    )
    result = run("reward", "shape", tmp_path / "second", episodes=1)
    assert "reward plugin 'function' at stage 'end'" in result.episodes[0].reason


def test_a_faulty_reset_fails_the_episode(tmp_path):
    result = run("environment", "string", tmp_path, episodes=2, at="reset")
    assert [e.status for e in result.episodes] == ["failed", "failed"]
    assert "reset returned str" in result.episodes[0].reason


def test_consecutive_failures_stop_the_run_cleanly_and_a_resume_skips_them(tmp_path):
    with pytest.raises(tddp.TddpError, match="stopped after 3 failed episodes in a row"):
        run("planner", "raise", tmp_path, episodes=50, max_failures=3)
    with tddp.Database(tmp_path / "run.sqlite", readonly=True) as db:
        assert [r.status for r in db.episodes()] == ["failed"] * 3
        assert db.integrity_check() == "ok"
    # Repaired, the run resumes after the recorded episodes.
    arm(None, None)
    task = task_of("fault-planner")
    result = tddp.learn(task, 5, tmp_path / "run.sqlite", progress=False, max_failures=3)
    assert result.skipped == 3 and [e.status for e in result.episodes] == ["done"] * 2


def test_max_failures_none_never_stops_and_a_bad_limit_is_refused(tmp_path):
    result = run("reward", "raise", tmp_path, episodes=12, max_failures=None)
    assert len(result.episodes) == 12
    with pytest.raises(tddp.TddpError, match="max_failures must be >= 1"):
        run(None, None, tmp_path / "x", episodes=1, max_failures=0)


def test_plan_reports_a_faulty_planner_as_a_plugin_fault():
    arm("planner", "none")
    task = task_of("fault-planner")
    with pytest.raises(PluginFault, match="planner plugin 'fault-planner' at stage 'start'"):
        task.plan("start", {"p": 0.1}, seed=0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["model", "reward", "planner", "environment"]),
    fault=st.sampled_from(FAULTS),
    after=st.integers(0, 3),
)
def test_hypothesis_any_fault_at_any_time_is_recorded_not_raised(
    kind, fault, after, tmp_path_factory
):
    path = tmp_path_factory.mktemp("run")
    result = run(kind, fault, path, episodes=4, after=after, max_failures=None)
    assert len(result.episodes) == 4
    with tddp.Database(path / "run.sqlite", readonly=True) as db:
        assert db.integrity_check() == "ok"
        assert len(db.episodes("running")) == 0
        assert all(r.total_reward is not None for r in db.episodes("done"))
        assert all(r.reason for r in db.episodes("failed"))


@pytest.mark.parametrize("kind", ["model", "reward", "planner", "environment"])
def test_a_memory_error_in_a_plugin_fails_its_episode_and_frees_its_batch(kind, tmp_path):
    """Not a traceback that ends the run and leaves the episode ``running``: the episode
    fails naming the plugin, the batch is freed before the next call, the run goes on."""
    BATCHES.clear()
    after = {"model": 0, "reward": 0, "planner": 1, "environment": 1}[kind]
    result = run(kind, "memory", tmp_path, episodes=4, after=after, max_failures=None)
    statuses = [e.status for e in result.episodes]
    assert statuses == ["done"] * after + ["failed"] * (4 - after)
    reasons = [e.reason for e in result.episodes if e.status == "failed"]
    assert all("MemoryError: out of memory (Unable to allocate 7.60 GiB" in r for r in reasons)
    if kind in PLUGIN:
        assert all(f"{kind} plugin {PLUGIN[kind]!r}" in r for r in reasons), reasons
    assert len(BATCHES) >= 4 - after and all(ref() is None for ref in BATCHES)
    with tddp.Database(tmp_path / "run.sqlite", readonly=True) as db:
        assert db.episodes("running") == []
        assert [r.status for r in db.episodes()] == statuses
