"""tddp.Database: round trips, queries, durability, refusals and concurrent writers."""

from __future__ import annotations

import csv
import json
import multiprocessing
import os
import signal
import sqlite3
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import tddp
from tddp import Database, DatabaseError
from tddp.core.database import SCHEMA_VERSION, writes

TASK, HASH = "pour", "a1b2c3"


def _chmod_stops_writes(directory: Path) -> bool:
    """Whether a read-only directory refuses new files here (not for root with CAP_DAC_OVERRIDE)."""
    probe = directory / "probe"
    probe.mkdir()
    probe.chmod(0o555)
    try:
        (probe / "file").touch()
    except PermissionError:
        return True
    else:
        (probe / "file").unlink()
        return False
    finally:
        probe.chmod(0o755)
        probe.rmdir()


def _bytes(path: Path) -> bytes:
    return path.read_bytes()


def _episode(db: Database, index: int, reward: float | None, status: str = "done") -> int:
    """An episode over stages s0 -> s1 -> s2 with actions at s0 and s1."""
    episode = db.begin_episode(index, seed=100 + index)
    db.record_observation(episode, "s0", [index, 0.5], action=[index * 0.1])
    db.record_observation(episode, "s1", [index + 1.0], action=[1.0, -1.0])
    db.record_observation(episode, "s2", [index * 2.0, 3.0, 4.0], reward=reward)
    db.finish_episode(episode, status=status, total_reward=reward)
    return episode


# -- round trip ------------------------------------------------------------------------------


def test_round_trip_is_bitwise(tmp_path):
    rng = np.random.default_rng(0)
    special = np.array([np.nan, -0.0, np.inf, -np.inf, 5e-324, 1 / 3, -1e308])
    state = np.concatenate([rng.standard_normal(9), special])
    action = rng.standard_normal(4).astype(np.float32)  # widened to float64 exactly
    reward = float(rng.standard_normal())
    path = tmp_path / "db.sqlite"
    with Database(path, TASK, HASH) as db:
        before = time.time()
        episode = db.begin_episode(0, seed=2**62 + 1)
        db.record_observation(episode, "grasp", state, action=action, reward=reward)
        db.record_observation(episode, "pour", state[:3])
        db.record_plan(episode, "grasp", "gd", value=-0.1 + 0.2, seconds=1 / 7, iterations=12)
        db.record_plan(episode, "grasp", "cma", value=np.float64(2.5), seconds=0.25, iterations=3)
        db.finish_episode(episode, total_reward=reward)
    with Database(path, readonly=True) as db:
        (row,) = db.episodes()
        observations = db.observations(episode)
        plans = db.plans(episode)
    assert (row.id, row.index, row.seed, row.status, row.reason) == (
        episode,
        0,
        2**62 + 1,
        "done",
        None,
    )
    assert (row.task_name, row.task_hash) == (TASK, HASH)
    assert row.total_reward == reward
    assert before <= row.started <= row.ended <= time.time()
    assert list(observations) == ["grasp", "pour"]
    grasp = observations["grasp"]
    assert grasp.state.dtype == np.float64 and grasp.state.shape == state.shape
    assert grasp.state.tobytes() == state.tobytes()
    assert grasp.action.tobytes() == action.astype(np.float64).tobytes()
    assert grasp.reward == reward
    assert observations["pour"].action is None and observations["pour"].reward is None
    assert observations["pour"].state.tobytes() == state[:3].tobytes()
    assert plans == [
        tddp.core.database.PlanRow("grasp", "gd", -0.1 + 0.2, 1 / 7, 12),
        tddp.core.database.PlanRow("grasp", "cma", 2.5, 0.25, 3),
    ]
    grasp.state[0] = 1.0  # arrays handed out are writable copies


def test_records_are_buffered_until_finish(tmp_path):
    path = tmp_path / "db.sqlite"
    with Database(path, TASK, HASH) as db:
        episode = db.begin_episode(0, seed=1)
        db.record_observation(episode, "s0", [1.0])
        db.record_plan(episode, "s0", "gd", 1.0, 0.1, 1)
        with Database(path, readonly=True) as other:
            assert [row.status for row in other.episodes()] == ["running"]
            assert other.observations(episode) == {} and other.plans(episode) == []
        db.finish_episode(episode, status="failed", reason="NaN observation")
        with Database(path, readonly=True) as other:
            (row,) = other.episodes()
            assert (row.status, row.reason, row.total_reward) == ("failed", "NaN observation", None)
            assert list(other.observations(episode)) == ["s0"]
            assert len(other.plans(episode)) == 1


def test_bad_calls_are_refused(tmp_path):
    with Database(tmp_path / "db.sqlite", TASK, HASH) as db:
        episode = db.begin_episode(0, seed=1)
        db.record_observation(episode, "s0", [1.0])
        with pytest.raises(DatabaseError, match="already recorded"):
            db.record_observation(episode, "s0", [2.0])
        with pytest.raises(ValueError, match="1-D"):
            db.record_observation(episode, "s1", [[1.0, 2.0]])
        with pytest.raises(ValueError, match="status"):
            db.finish_episode(episode, status="ok")
        with pytest.raises(DatabaseError, match="begin_episode"):
            db.record_observation(episode + 99, "s0", [1.0])
        db.finish_episode(episode)
        with pytest.raises(DatabaseError, match="already done"):
            db.begin_episode(0, seed=1)
        with pytest.raises(DatabaseError, match="done"):
            db.finish_episode(episode)
        assert db.done_indices() == {0}
    with pytest.raises(DatabaseError, match="closed"):
        db.episodes()
    with Database(tmp_path / "db.sqlite", readonly=True) as db:
        with pytest.raises(DatabaseError, match="readonly=True"):
            db.begin_episode(1, seed=1)


# -- queries ---------------------------------------------------------------------------------


def test_best_episodes_by_reward_then_index(tmp_path):
    with Database(tmp_path / "db.sqlite", TASK, HASH) as db:
        for index, reward in enumerate([1.0, 3.0, -2.0, 3.0, None, 2.0]):
            _episode(db, index, reward)
        _episode(db, 6, 10.0, status="failed")  # failed episodes are never "best"
        db.begin_episode(7, seed=0)  # nor running ones
        best = db.best_episodes(4)
        assert [row.index for row in best] == [1, 3, 5, 0]
        assert [row.total_reward for row in best] == [3.0, 3.0, 2.0, 1.0]
        assert [row.index for row in db.best_episodes(10, min_reward=2.0)] == [1, 3, 5]
        assert db.best_episodes(0) == []
        assert db.done_indices() == {0, 1, 2, 3, 4, 5, 6}
        assert [row.index for row in db.episodes("running")] == [7]
        assert [row.index for row in db.episodes()] == list(range(8))


def test_actions_from(tmp_path):
    with Database(tmp_path / "db.sqlite", TASK, HASH) as db:
        episode = _episode(db, 4, 1.0)
        actions = db.actions_from(episode, ["s1", "s2"])
        assert list(actions) == ["s1"]  # s2 has no action
        np.testing.assert_array_equal(actions["s1"], [1.0, -1.0])
        actions = db.actions_from(episode, ["s0", "s1", "s2"])
        assert list(actions) == ["s0", "s1"]
        np.testing.assert_array_equal(actions["s0"], [0.4])
        assert db.actions_from(episode, ["missing"]) == {}


def test_samples_with_and_without_actions(tmp_path):
    with Database(tmp_path / "db.sqlite", TASK, HASH) as db:
        empty_x, empty_y = db.samples(["s0"], "s1")
        assert empty_x.shape == (0, 0) and empty_y.shape == (0, 0)
        _episode(db, 0, 1.0)
        # Episode 1 lacks s1: skipped for every process that needs s1.
        episode = db.begin_episode(1, seed=1)
        db.record_observation(episode, "s0", [9.0, 9.0], action=[9.0])
        db.record_observation(episode, "s2", [9.0, 9.0, 9.0])
        db.finish_episode(episode, total_reward=0.0)
        _episode(db, 2, None, status="failed")  # failed episodes are samples too
        running = db.begin_episode(3, seed=3)  # running ones are not
        db.record_observation(running, "s0", [7.0, 7.0], action=[7.0])

        x, y = db.samples(["s0"], "s1")
        np.testing.assert_array_equal(x, [[0.0, 0.5], [2.0, 0.5]])
        np.testing.assert_array_equal(y, [[1.0], [3.0]])

        x, y = db.samples(["s0"], "s1", action_stages=["s0", "s1"])
        np.testing.assert_array_equal(x, [[0.0, 0.5, 0.0], [2.0, 0.5, 0.2]])

        # Two inputs: states in input order, then the actions of listed input stages.
        x, y = db.samples(["s1", "s0"], "s2", action_stages=["s0", "s1"])
        np.testing.assert_array_equal(
            x, [[1.0, 0.0, 0.5, 1.0, -1.0, 0.0], [3.0, 2.0, 0.5, 1.0, -1.0, 0.2]]
        )
        np.testing.assert_array_equal(y, [[0.0, 3.0, 4.0], [4.0, 3.0, 4.0]])

        x, y = db.samples(["s0"], "s2", action_stages=["s0"])  # episode 1 has both
        np.testing.assert_array_equal(x[:, 2], [0.0, 9.0, 0.2])
        assert y.shape == (3, 3)

        # An action stage that recorded no action cannot give a sample.
        x, y = db.samples(["s2"], "s0", action_stages=["s2"])
        assert x.shape == (0, 0) and y.shape == (0, 0)


def test_samples_refuse_inconsistent_dimensions(tmp_path):
    with Database(tmp_path / "db.sqlite", TASK, HASH) as db:
        for index, state in enumerate([[1.0], [1.0, 2.0]]):
            episode = db.begin_episode(index, seed=index)
            db.record_observation(episode, "a", state)
            db.record_observation(episode, "b", [0.0])
            db.finish_episode(episode)
        with pytest.raises(DatabaseError, match="'a' has different dimensions"):
            db.samples(["a"], "b")


# -- durability ------------------------------------------------------------------------------


def test_running_episode_left_by_a_crash_is_redone(tmp_path):
    path = tmp_path / "db.sqlite"
    db = Database(path, TASK, HASH)
    _episode(db, 0, 1.0)
    crashed = db.begin_episode(1, seed=11)
    db.record_observation(crashed, "s0", [5.0])
    db.close()  # the run stops before finish_episode, as if killed

    with Database(path, TASK, HASH) as db:
        assert [(row.index, row.status) for row in db.episodes()] == [(0, "done"), (1, "running")]
        assert db.done_indices() == {0}
        redone = db.begin_episode(1, seed=11)
        assert redone != crashed
        db.record_observation(redone, "s0", [6.0])
        db.finish_episode(redone, total_reward=2.0)
        assert [(row.id, row.status) for row in db.episodes()][1] == (redone, "done")
        assert db.observations(crashed) == {}
        assert db.observations(redone)["s0"].state.tolist() == [6.0]


def test_finish_is_atomic_when_it_fails_midway(tmp_path, monkeypatch):
    path = tmp_path / "db.sqlite"
    with Database(path, TASK, HASH) as db:
        episode = db.begin_episode(0, seed=0)
        db.record_observation(episode, "s0", [1.0], action=[2.0])
        db.record_plan(episode, "s0", "gd", 1.0, 0.5, 4)

        def fail(*args):
            raise RuntimeError("disk vanished")

        monkeypatch.setattr(writes, "insert_plans", fail)  # after the observations are inserted
        with pytest.raises(RuntimeError, match="disk vanished"):
            db.finish_episode(episode, total_reward=3.0)
        with Database(path, readonly=True) as other:
            assert [row.status for row in other.episodes()] == ["running"]
            assert other.done_indices() == set()
            assert other.observations(episode) == {}
            assert other.samples(["s0"], "s0")[0].shape == (0, 0)
        monkeypatch.undo()
        db.finish_episode(episode, total_reward=3.0)  # the buffer survived: finish again
        assert db.episodes()[0].status == "done"
        assert len(db.observations(episode)) == 1 and len(db.plans(episode)) == 1


def _die_inside_finish(path: str) -> None:
    """Child process: SIGKILL itself inside the finish transaction, after the observations."""
    db = Database(path, TASK, HASH)
    episode = db.begin_episode(0, seed=0)
    db.record_observation(episode, "s0", [1.0])
    db.record_plan(episode, "s0", "gd", 1.0, 0.5, 4)
    writes.insert_plans = lambda *args: os.kill(os.getpid(), signal.SIGKILL)
    db.finish_episode(episode, total_reward=1.0)


def test_sigkill_inside_finish_leaves_a_running_episode_that_is_redone(tmp_path):
    path = tmp_path / "db.sqlite"
    child = multiprocessing.get_context("spawn").Process(target=_die_inside_finish, args=[path])
    child.start()
    child.join(60)
    assert child.exitcode == -signal.SIGKILL
    with Database(path, TASK, HASH) as db:
        assert db.integrity_check() == "ok"
        (row,) = db.episodes()
        assert row.status == "running" and db.observations(row.id) == {}
        assert db.plans(row.id) == []
        redone = db.begin_episode(0, seed=0)
        db.record_observation(redone, "s0", [2.0])
        db.finish_episode(redone)
        assert [row.id for row in db.episodes()] == [redone]
        assert db.samples(["s0"], "s0")[0].tolist() == [[2.0]]


# -- refusals: nothing is overwritten ---------------------------------------------------------


def _set_meta(path: Path, key: str, value: str) -> None:
    connection = sqlite3.connect(path)
    with connection:
        connection.execute("UPDATE meta SET value = ? WHERE key = ?", (value, key))
    connection.close()


@pytest.mark.parametrize(
    ("version", "message"),
    [(str(SCHEMA_VERSION + 1), "newer tddp"), ("0", "does not read"), ("two", "unknown schema")],
)
def test_schema_version_mismatch(tmp_path, version, message):
    path = tmp_path / "db.sqlite"
    Database(path, TASK, HASH).close()
    _set_meta(path, "schema_version", version)
    before = _bytes(path)
    with pytest.raises(DatabaseError, match=message) as raised:
        Database(path, TASK, HASH)
    assert str(path) in str(raised.value)
    assert _bytes(path) == before


def _sqlite_of_another_program(path: Path) -> None:
    connection = sqlite3.connect(path)
    connection.execute("CREATE TABLE invoices (id INTEGER PRIMARY KEY, amount REAL)")
    connection.commit()
    connection.close()


@pytest.mark.parametrize("kind", ["random bytes", "text", "damaged sqlite", "other sqlite"])
def test_corrupt_or_foreign_file_is_refused_untouched(tmp_path, kind):
    path = tmp_path / "db.sqlite"
    rng = np.random.default_rng(5)
    if kind == "random bytes":
        path.write_bytes(rng.bytes(8192))
    elif kind == "text":
        path.write_text("episode,reward\n0,1.5\n")
    elif kind == "damaged sqlite":
        path.write_bytes(b"SQLite format 3\x00" + rng.bytes(8192 - 16))
    else:
        _sqlite_of_another_program(path)
    before = _bytes(path)
    with pytest.raises(DatabaseError) as raised:
        Database(path, TASK, HASH)
    message = str(raised.value)
    assert str(path) in message
    assert "untouched" in message or "damaged" in message
    assert _bytes(path) == before


def test_database_of_another_task_is_refused_unless_reused(tmp_path):
    path = tmp_path / "db.sqlite"
    with Database(path, TASK, HASH) as db:
        _episode(db, 0, 1.0)
    before = _bytes(path)
    with pytest.raises(DatabaseError) as raised:
        Database(path, "stir", "ffff00")
    message = str(raised.value)
    for part in (str(path), TASK, HASH, "stir", "ffff00", "reuse=True", "--reuse-db"):
        assert part in message
    assert _bytes(path) == before

    with Database(path, "stir", "ffff00", reuse=True) as db:
        assert (db.created_task_name, db.created_task_hash) == (TASK, HASH)
        _episode(db, 1, 2.0)
        assert [(row.task_name, row.task_hash) for row in db.episodes()] == [
            (TASK, HASH),
            ("stir", "ffff00"),
        ]
    with Database(path, TASK, HASH) as db:  # the recorded task is still the first one
        assert len(db.episodes()) == 2


def test_locked_database_gives_a_clear_error(tmp_path):
    path = tmp_path / "db.sqlite"
    with Database(path, TASK, HASH) as db:
        _episode(db, 0, 1.0)
    before = _bytes(path)

    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("PRAGMA locking_mode = EXCLUSIVE")
    holder.execute("BEGIN EXCLUSIVE")
    try:
        start = time.monotonic()
        with pytest.raises(DatabaseError, match="locked by another connection") as raised:
            Database(path, TASK, HASH, timeout=0.2)
        assert time.monotonic() - start < 10
        assert str(path) in str(raised.value) and "timeout" in str(raised.value)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert _bytes(path) == before


def test_write_lock_held_elsewhere_fails_the_write_not_the_data(tmp_path):
    path = tmp_path / "db.sqlite"
    with Database(path, TASK, HASH, timeout=0.2) as db:
        episode = db.begin_episode(0, seed=0)
        db.record_observation(episode, "s0", [1.0])
        holder = sqlite3.connect(path, isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")
        try:
            assert [row.status for row in db.episodes()] == ["running"]  # WAL: reads go on
            with pytest.raises(DatabaseError, match="locked by another connection"):
                db.finish_episode(episode, total_reward=1.0)
            with pytest.raises(DatabaseError, match="locked by another connection"):
                db.begin_episode(1, seed=1)
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        db.finish_episode(episode, total_reward=1.0)  # retried once the lock is gone
        assert [row.index for row in db.episodes("done")] == [0]
        assert db.observations(episode)["s0"].state.tolist() == [1.0]


def test_path_under_a_file_is_refused(tmp_path):
    # Fails for every user, root included: a file cannot hold a directory.
    blocker = tmp_path / "results"
    blocker.write_text("not a directory")
    with pytest.raises(DatabaseError, match="is a file, not a directory"):
        Database(blocker / "db.sqlite", TASK, HASH)
    with pytest.raises(DatabaseError, match="is a file, not a directory"):
        Database(blocker / "runs" / "db.sqlite", TASK, HASH)
    assert blocker.read_text() == "not a directory"


def test_directory_path_is_refused(tmp_path):
    with pytest.raises(DatabaseError, match="is a directory"):
        Database(tmp_path, TASK, HASH)


def test_readonly_open_never_creates(tmp_path):
    path = tmp_path / "db.sqlite"
    with pytest.raises(DatabaseError, match="does not exist"):
        Database(path, readonly=True)
    assert not path.exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_directory_nobody_can_write_is_refused():
    # /proc refuses new files even to root, unlike a chmod-ed directory.
    path = Path("/proc") / f"tddp-test-{os.getpid()}.sqlite"
    with pytest.raises(DatabaseError, match="cannot open") as raised:
        Database(path, TASK, HASH)
    assert str(path) in str(raised.value)
    assert not path.exists()


def test_read_only_directory_is_refused(tmp_path):
    if not _chmod_stops_writes(tmp_path):
        pytest.skip("this user (root) may write into read-only directories; see the /proc test")
    directory = tmp_path / "frozen"
    directory.mkdir()
    existing = directory / "old.sqlite"
    with Database(existing, TASK, HASH) as db:
        _episode(db, 0, 1.0)
    before = _bytes(existing)
    directory.chmod(0o555)
    try:
        with pytest.raises(DatabaseError, match="cannot open"):
            Database(directory / "new.sqlite", TASK, HASH)
        assert not (directory / "new.sqlite").exists()
        with pytest.raises(DatabaseError) as raised:  # WAL needs its -shm file beside it
            with Database(existing, TASK, HASH) as db:
                db.episodes()
        assert str(existing) in str(raised.value)
    finally:
        directory.chmod(0o755)
    assert _bytes(existing) == before


# -- concurrent writers ----------------------------------------------------------------------


def _write_episodes(path: str, first: int, count: int, barrier) -> None:
    """Child process: start with the other writer, then write ``count`` episodes."""
    barrier.wait(60)
    rng = np.random.default_rng(first)
    with Database(path, TASK, HASH, timeout=60) as db:
        for index in range(first, first + count):
            episode = db.begin_episode(index, seed=index)
            db.record_observation(episode, "s0", rng.standard_normal(3), action=[float(index)])
            db.record_observation(episode, "s1", rng.standard_normal(2), reward=float(index))
            db.record_plan(episode, "s0", "gd", float(index), 0.01, index)
            db.finish_episode(episode, total_reward=float(index))


def test_two_processes_write_one_file(tmp_path):
    path = str(tmp_path / "shared.sqlite")  # created by whichever writer gets there first
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(2)
    writers = [
        context.Process(target=_write_episodes, args=(path, first, 20, barrier))
        for first in (0, 20)
    ]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join(120)
    assert [writer.exitcode for writer in writers] == [0, 0]
    with Database(path, TASK, HASH) as db:
        assert db.integrity_check() == "ok"
        rows = db.episodes()
        assert [row.index for row in rows] == list(range(40))
        assert {row.status for row in rows} == {"done"}
        assert all(row.total_reward == row.index for row in rows)
        x, y = db.samples(["s0"], "s1", action_stages=["s0"])
        assert x.shape == (40, 4) and y.shape == (40, 2)
        np.testing.assert_array_equal(x[:, 3], np.arange(40.0))
        assert all(len(db.plans(row.id)) == 1 for row in rows)


# -- export ----------------------------------------------------------------------------------


def _filled(tmp_path) -> Database:
    db = Database(tmp_path / "db.sqlite", TASK, HASH)
    episode = db.begin_episode(0, seed=3)
    db.record_observation(episode, "s0", [0.1, np.nan], action=[-2.5])
    db.record_observation(episode, "s1", [1 / 3], reward=0.75)
    db.record_plan(episode, "s0", "gd", -1.25, 0.5, 7)
    db.finish_episode(episode, total_reward=0.75)
    failed = db.begin_episode(1, seed=4)
    db.finish_episode(failed, status="failed", reason="simulator diverged")
    return db


def test_export_csv(tmp_path):
    with _filled(tmp_path) as db:
        paths = db.export_csv(tmp_path / "out")
    assert [path.name for path in paths] == [
        "episodes.csv",
        "observations.csv",
        "plans.csv",
        "branches.csv",
    ]
    episodes, observations, plans, branches = (
        list(csv.DictReader(path.open(newline="", encoding="utf-8"))) for path in paths
    )
    assert [(row["index"], row["status"], row["reason"]) for row in episodes] == [
        ("0", "done", ""),
        ("1", "failed", "simulator diverged"),
    ]
    assert list(episodes[0]) == [
        "id", "index", "task_name", "task_hash", "seed", "status", "reason", "total_reward",
        "started", "ended",
    ]  # fmt: skip
    assert (episodes[0]["task_name"], episodes[0]["seed"]) == (TASK, "3")
    assert float(episodes[0]["total_reward"]) == 0.75 and episodes[1]["total_reward"] == ""
    assert [row["stage"] for row in observations] == ["s0", "s1"]
    assert json.loads(observations[0]["state"]) == [0.1, None]  # NaN -> null
    assert json.loads(observations[0]["action"]) == [-2.5]
    assert observations[0]["reward"] == "" and float(observations[1]["reward"]) == 0.75
    assert json.loads(observations[1]["state"]) == [1 / 3]  # shortest repr: exact
    assert observations[1]["action"] == ""
    assert plans == [
        {
            "episode": episodes[0]["id"],
            "index": "0",
            "stage": "s0",
            "planner": "gd",
            "value": "-1.25",
            "seconds": "0.5",
            "iterations": "7",
        }
    ]
    assert not list((tmp_path / "out").glob(".*tmp"))


def test_export_json(tmp_path):
    with _filled(tmp_path) as db:
        path = db.export_json(tmp_path / "out" / "episodes.json")
        rows = db.episodes()
    document = json.loads(path.read_text(encoding="utf-8"))
    assert document["schema_version"] == SCHEMA_VERSION
    assert (document["task_name"], document["task_hash"]) == (TASK, HASH)
    first, second = document["episodes"]
    assert first["id"] == rows[0].id and first["started"] == rows[0].started
    assert (first["index"], first["seed"], first["status"], first["total_reward"]) == (
        0,
        3,
        "done",
        0.75,
    )
    assert first["observations"] == [
        {"stage": "s0", "state": [0.1, None], "action": [-2.5], "reward": None},
        {"stage": "s1", "state": [1 / 3], "action": None, "reward": 0.75},
    ]
    assert first["plans"] == [
        {"stage": "s0", "planner": "gd", "value": -1.25, "seconds": 0.5, "iterations": 7}
    ]
    assert (second["status"], second["reason"], second["observations"]) == (
        "failed",
        "simulator diverged",
        [],
    )


def test_record_state_is_written_with_the_episode_and_latest_state_reads_the_last(tmp_path):
    from tddp import Database

    path = tmp_path / "states.sqlite"
    with Database(path) as db:
        assert db.latest_state("planner") is None
        for index in range(3):
            episode = db.begin_episode(index, seed=index)
            db.record_state(episode, "planner", {"a|x0|states": np.full((2, 2), index)})
            if index < 2:
                db.finish_episode(episode, total_reward=0.0)
        # the third episode is still running: its state is not visible
        np.testing.assert_array_equal(
            db.latest_state("planner")["a|x0|states"], np.full((2, 2), 1.0)
        )


def test_the_switch_to_wal_waits_for_a_writer_of_another_connection(tmp_path):
    # The switch upgrades a read lock to a write lock, for which SQLite does not call its
    # busy handler: before, it failed at once with "locked (waited 30 s)" while another
    # connection (another process creating the schema or beginning an episode) wrote.
    path = tmp_path / "journal.sqlite"
    with Database(path, TASK, HASH) as db:
        _episode(db, 0, 1.0)
    with sqlite3.connect(path) as connection:
        connection.execute("PRAGMA journal_mode = DELETE")
    connection.close()
    holding, release = threading.Event(), threading.Event()

    def hold_the_write_lock():
        holder = sqlite3.connect(path, isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")
        holding.set()
        release.wait(60)
        time.sleep(0.3)  # the switch below is already waiting (or failed, before)
        holder.execute("COMMIT")
        holder.close()

    thread = threading.Thread(target=hold_the_write_lock)
    thread.start()
    try:
        assert holding.wait(60)
        with Database(path, TASK, HASH, timeout=60) as db:  # reads: no lock needed
            release.set()
            _episode(db, 1, 2.0)  # its first write switches to WAL
            assert db.connection.query("PRAGMA journal_mode") == [("wal",)]
    finally:
        release.set()
        thread.join(60)
    with Database(path, readonly=True) as db:
        assert [row.index for row in db.episodes()] == [0, 1]
