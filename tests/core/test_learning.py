"""The on-line learning loop: learning, resuming after SIGKILL, failures, bad databases."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import tddp

DATA = Path(__file__).parents[1] / "data"
TASK = DATA / "learn-task.yaml"
PLUGINS = DATA / "learn_plugins.py"


def flaky_task(tmp_path, **options):
    spec = yaml.safe_load(TASK.read_text())
    spec["environment"]["plugin"] = "flaky-simulated"
    spec["environment"].update(options)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(spec))
    tddp.core.registry.load_module(str(PLUGINS))
    return path


def test_learning_improves_reward(tmp_path):
    """Seeded: the mean of the last 10 of 40 episodes beats the first 10 by at least 0.1
    (measured: first ≈ -0.45, last ≈ -0.01)."""
    task = tddp.load_task(TASK)
    result = tddp.learn(task, 40, tmp_path / "run.sqlite", seed=11, progress=False)
    rewards = np.array(result.rewards)
    assert len(rewards) == 40
    first, last = rewards[:10].mean(), rewards[-10:].mean()
    assert last > first + 0.1, (first, last)


def dump(path):
    """Everything but timings, for comparing runs."""
    with tddp.Database(path, readonly=True) as db:
        rows = []
        for episode in db.episodes():
            obs = db.observations(episode.id)
            rows.append(
                (
                    episode.index,
                    episode.seed,
                    episode.status,
                    episode.total_reward,
                    [
                        (
                            s,
                            o.state.tobytes(),
                            None if o.action is None else o.action.tobytes(),
                            o.reward,
                        )
                        for s, o in sorted(obs.items())
                    ],
                )
            )
        return rows


def run_cli(task, db, episodes, **kw):
    cmd = [
        sys.executable,
        "-m",
        "tddp.cli",
        "learn",
        str(task),
        "--episodes",
        str(episodes),
        "--db",
        str(db),
        "--seed",
        "5",
        "--plugins",
        str(PLUGINS),
        "--quiet",
    ]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def done_count(db):
    if not Path(db).exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as connection:
            return connection.execute(
                "SELECT COUNT(*) FROM episodes WHERE status != 'running'"
            ).fetchone()[0]
    except sqlite3.Error:
        return 0


def test_sigkill_at_three_points_then_resume_equals_uninterrupted_run(tmp_path):
    task = flaky_task(tmp_path, delay=0.1)
    episodes = 14
    reference = tmp_path / "reference.sqlite"
    assert run_cli(task, reference, episodes).wait(timeout=300) == 0

    killed = tmp_path / "killed.sqlite"
    for k, point in enumerate((2, 6, 10)):
        process = run_cli(task, killed, episodes)
        deadline = time.monotonic() + 120
        while done_count(killed) < point and time.monotonic() < deadline:
            if process.poll() is not None:
                break
            time.sleep(0.005)
        time.sleep(0.035 * k)  # land at different places inside an episode
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        assert done_count(killed) < episodes
    assert run_cli(task, killed, episodes).wait(timeout=300) == 0
    assert dump(killed) == dump(reference)
    with tddp.Database(killed, readonly=True) as db:
        assert [e.index for e in db.episodes()] == list(range(episodes))
        assert db.integrity_check() == "ok"


def test_failed_episodes_are_recorded_and_the_run_completes(tmp_path):
    task = tddp.load_task(flaky_task(tmp_path, fail_every=3))
    result = tddp.learn(task, 12, tmp_path / "run.sqlite", seed=2, progress=False)
    statuses = [e.status for e in result.episodes]
    assert len(statuses) == 12 and "failed" in statuses and "done" in statuses
    with tddp.Database(tmp_path / "run.sqlite", readonly=True) as db:
        failed = db.episodes("failed")
        assert failed and all("simulated breakdown" in e.reason for e in failed)
        assert all(e.seed % 3 == 0 for e in failed)


def test_resume_with_another_task_definition_is_refused(tmp_path):
    db = tmp_path / "run.sqlite"
    tddp.learn(tddp.load_task(TASK), 3, db, seed=1, progress=False)
    spec = yaml.safe_load(TASK.read_text())
    spec["stages"]["end"]["reward"]["target"]["r"] = 0.1
    other = tddp.load_task(spec)
    with pytest.raises(tddp.DatabaseError, match="reuse"):
        tddp.learn(other, 3, db, seed=1, progress=False)
    result = tddp.learn(other, 4, db, seed=1, reuse=True, progress=False)
    assert result.skipped == 3 and len(result.episodes) == 1


def test_cli_reports_a_corrupt_database_without_touching_it(tmp_path):
    db = tmp_path / "run.sqlite"
    db.write_bytes(b"this is not a database" * 100)
    before = db.read_bytes()
    result = subprocess.run(
        [sys.executable, "-m", "tddp.cli", "learn", str(TASK), "-n", "2", "--db", str(db)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 1
    assert str(db) in result.stderr and "Traceback" not in result.stderr
    assert db.read_bytes() == before


def test_warm_start_trains_models_before_the_run(tmp_path):
    warm = tmp_path / "warm.sqlite"
    tddp.learn(tddp.load_task(TASK), 20, warm, seed=3, progress=False)
    task = tddp.load_task(TASK)
    result = tddp.learn(task, 5, tmp_path / "run.sqlite", seed=4, warm=[warm], progress=False)
    assert all(p.model.ready for p in task.graph.processes)
    assert np.mean(result.rewards) > -0.1


def test_planner_state_is_restored_so_a_resumed_gd_run_equals_an_uninterrupted_one(tmp_path):
    spec = yaml.safe_load(TASK.read_text())
    spec["planner"] = {"plugin": "gd", "noise": True}

    def rewards(path):
        with tddp.Database(path, readonly=True) as db:
            return [e.total_reward for e in db.episodes()]

    tddp.learn(tddp.load_task(spec), 9, tmp_path / "whole.sqlite", seed=3, progress=False)
    for episodes in (4, 7, 9):  # a fresh process would see exactly this: a new task object
        tddp.learn(
            tddp.load_task(spec), episodes, tmp_path / "parts.sqlite", seed=3, progress=False
        )
    assert rewards(tmp_path / "parts.sqlite") == rewards(tmp_path / "whole.sqlite")
    with tddp.Database(tmp_path / "parts.sqlite", readonly=True) as db:
        state = db.latest_state("planner")
    assert state and any(key.startswith("points|") for key in state)
