"""The episode runner: callbacks, recorded indices, model updates, the database it plans from."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import tddp
from tddp.core.learning import episode_seeds, run_episodes
from tddp.reporting import EpisodeProgress, RewardSummary

TASK = Path(__file__).parents[1] / "data" / "learn-task.yaml"


class Collect:
    def __init__(self):
        self.outcomes = []

    def on_episode(self, outcome):
        self.outcomes.append(outcome)


def lwr_samples(task) -> int:
    return sum(len(getattr(p.model, "inputs", ())) for p in task.graph.processes if p.model.learned)


def test_callbacks_see_every_episode_and_indices_map_to_records(tmp_path):
    task = tddp.load_task(TASK)
    collect = Collect()
    with tddp.Database(tmp_path / "run.sqlite", task.name, task.hash) as db:
        outcomes = run_episodes(
            task, [0, 1, 2], 5, db, stored_index=lambda i: 10 + i, callbacks=[collect]
        )
        assert collect.outcomes == outcomes
        assert [o.index for o in outcomes] == [0, 1, 2]
        assert [o.seed for o in outcomes] == [episode_seeds(5, i)[0] for i in range(3)]
        rows = db.episodes()
        assert [r.index for r in rows] == [10, 11, 12]
        assert [r.seed for r in rows] == [o.seed for o in outcomes]
        assert [r.total_reward for r in rows] == [o.total_reward for o in outcomes]


def test_update_false_leaves_the_models_and_plans_from_another_database(tmp_path):
    task = tddp.load_task(TASK)
    with tddp.Database(tmp_path / "models.sqlite", task.name, task.hash) as models:
        run_episodes(task, range(6), 1, models)
        learned = [p.model for p in task.graph.processes if p.model.learned]
        assert learned and all(m.ready for m in learned)
        assert [m.sample_count for m in learned] == [6, 6]
        with tddp.Database(tmp_path / "test.sqlite", task.name, task.hash) as record:
            outcomes = run_episodes(task, [0, 1], 1, record, models=models, update=False)
            assert len(record.episodes()) == 2 and len(models.episodes()) == 6
        assert [m.sample_count for m in learned] == [6, 6]  # no update from test episodes
    # The same seeds and models in a second task give the same test episodes.
    again = tddp.load_task(TASK)
    with tddp.Database(tmp_path / "models.sqlite", again.name, again.hash) as models:
        tddp.core.learning.warm_start(again, models)
        with tddp.Database(tmp_path / "again.sqlite", again.name, again.hash) as record:
            repeat = run_episodes(again, [0, 1], 1, record, models=models, update=False)
    assert [o.total_reward for o in repeat] == [o.total_reward for o in outcomes]


def test_reward_summary_leaves_out_failed_episodes():
    summary = RewardSummary.of([1.0, None, 3.0] + [0.0] * 9)
    assert summary.count == 11 and summary.max == 3.0 and summary.min == 0.0
    assert summary.mean == 4.0 / 11 and summary.last10 == 0.3
    empty = RewardSummary.of([None])
    assert empty.count == 0 and np.isnan(empty.mean) and np.isnan(empty.last10)


def test_episode_progress_writes_one_line_per_episode(capsys):
    class Outcome:
        def __init__(self, index, reward, reason=None):
            self.index, self.total_reward, self.seconds, self.reason = index, reward, 0.5, reason

    with EpisodeProgress(3, 1, "log", recent=[1.0]) as bar:
        bar.on_episode(Outcome(1, 3.0))
        bar.on_episode(Outcome(2, None, "simulator exploded"))
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        "episode 2/3  reward 3  avg10 2  (0.50 s)",
        "episode 3/3  reward failed  avg10 2  (0.50 s)  failed: simulator exploded",
    ]
