"""`tddp experiment --check` estimates the time (issue 27.5): episodes × one measured episode."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from tddp.cli import app
from tddp.experiments import load_experiment
from tddp.experiments.estimate import Estimate, count

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parents[2]


def offline_file(tmp_path) -> Path:
    text = (DATA / "offline.yaml").read_text()
    path = tmp_path / "exp.yaml"
    path.write_text(text.replace("../../data/", str(ROOT / "tests" / "data") + "/"))
    return path


def test_online_counts_conditions_times_trials_times_episodes():
    experiment = load_experiment(DATA / "online.yaml")
    assert count(experiment, 2) == (3 * 2, 6, 0)


def test_offline_counts_test_episodes_and_the_shared_random_ones(tmp_path):
    experiment = load_experiment(offline_file(tmp_path))
    offline = experiment.spec.offline
    trials, per_trial, random = count(experiment, 2)
    assert trials == len(experiment.conditions) * experiment.spec.trials
    assert per_trial == len(offline.model_sets) * offline.test_episodes
    assert random == sum(offline.model_sets.values())  # shared: one database per model set


def test_the_time_is_rounds_of_workers_times_the_episode():
    estimate = Estimate(trials=10, episodes_per_trial=30, random_episodes=0, workers=2,
                        episode_seconds=5.0)  # fmt: skip
    assert estimate.episodes == 300
    assert estimate.seconds == pytest.approx(5 * 30 * 5.0)  # 5 rounds of 2 trials
    assert "300 episodes (10 trials × 30) on 2 worker(s)" in estimate.line()
    assert "about 12 min" in estimate.line()
    three = Estimate(trials=3, episodes_per_trial=4, random_episodes=0, workers=2,
                     episode_seconds=1.0)  # fmt: skip
    assert three.seconds == pytest.approx(2 * 4)


def test_check_prints_the_estimate_after_validating():
    result = CliRunner().invoke(
        app, ["experiment", str(DATA / "online.yaml"), "--check", "-w", "3"]
    )
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].endswith("3 conditions × 2 trials")
    assert lines[1].startswith("estimate: 36 episodes (6 trials × 6) on 3 worker(s), at ")
