"""The trial step and statistics that ``tddp.experiments`` exposes for analyses (paper/)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import tddp
import tddp.experiments as experiments

TASK = Path(__file__).parents[1] / "data" / "learn-task.yaml"


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> Path:
    """A database of 6 random-action episodes of the LWR task (a model set)."""
    path = tmp_path_factory.mktemp("models") / "models.sqlite"
    tddp.learn(tddp.load_task(TASK), episodes=6, database=path, seed=3, progress=False)
    return path


def sample_counts(task) -> list[int]:
    return [len(process.model.samples[0]) for process in task.graph.processes]


def test_the_names_are_public():
    for name in ("warm_start", "mean_se", "wilson", "paired_difference"):
        assert name in experiments.__all__
        assert getattr(experiments, name).__doc__


def test_warm_start_gives_the_models_every_sample_of_the_database(models):
    task = tddp.load_task(TASK)
    assert sample_counts(task) == [0, 0]
    with tddp.Database(models, readonly=True) as db:
        added = experiments.warm_start(task, db)
    assert sample_counts(task) == [6, 6] and added == 12


def test_warm_start_refuses_the_database_of_another_task(models, tmp_path):
    spec = yaml.safe_load(TASK.read_text(encoding="utf-8"))
    spec["stages"]["middle"]["state"] = {"q": None, "q2": None}
    spec["environment"]["truth"]["middle"] = {
        "plugin": "linear",
        "A": [[0.6], [0.1]],
        "B": [[0.8], [0.2]],
        "noise": 1.0e-4,
    }
    spec["environment"]["truth"]["end"] = {"plugin": "linear", "A": [[1.5, 0.0]], "noise": 1e-4}
    wider = tddp.load_task(spec)
    with (
        tddp.Database(models, readonly=True) as db,
        pytest.raises(tddp.TddpError, match="this task expects"),
    ):
        experiments.warm_start(wider, db)


def test_warm_started_test_episodes_plan_on_the_models_without_learning(models, tmp_path):
    """paper/why-lwrex/simulate.py's off-line trial: warm_start, then tddp.run_episodes
    with models= and update=False."""
    task = tddp.load_task(TASK)
    with tddp.Database(models, readonly=True) as db:
        experiments.warm_start(task, db)
        record = tddp.Database(tmp_path / "tests.sqlite", task_name=task.name, task_hash=task.hash)
        with record:
            results = tddp.run_episodes(task, range(3), 11, record, models=db, update=False)
            rows = sorted(record.episodes(), key=lambda r: r.index)
        assert len(db.episodes()) == 6  # the model database is only read
    assert sample_counts(task) == [6, 6]  # the models did not learn from the tests
    assert [r.index for r in results] == [0, 1, 2]
    assert [r.index for r in rows] == [0, 1, 2]
    assert [r.total_reward for r in rows] == [r.total_reward for r in results]
    again = tddp.load_task(TASK)
    with tddp.Database(models, readonly=True) as db:
        experiments.warm_start(again, db)
        with tddp.Database(
            tmp_path / "again.sqlite", task_name=task.name, task_hash=task.hash
        ) as r:
            repeat = tddp.run_episodes(again, [2], 11, r, models=db, update=False)
    assert repeat[0].total_reward == results[2].total_reward  # an index gives its episode


def test_the_statistics_are_those_of_the_comparisons():
    mean, se = experiments.mean_se([1.0, 3.0])
    assert (mean, se) == (2.0, 1.0)
    low, high = experiments.wilson(0, 10)
    assert low == 0.0 and 0.0 < high < 0.35
    diff = experiments.paired_difference(np.array([1.0, 2.0, 3.5]), np.array([0.5, 2.0, 3.0]))
    assert diff.mean == pytest.approx(1.0 / 3.0)
    assert (diff.wins, diff.losses, diff.ties) == (2, 0, 1)
    assert diff.low <= diff.mean <= diff.high and not math.isnan(diff.low)
