"""Damaged contents inside a valid SQLite file: every reader (learn, plan, export, the
samples, the planner state) raises the one DatabaseError naming the row; a file failing
SQLite's quick_check is refused before anything is written; a refused open of a
rollback-journal file leaves its bytes as they were."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import tddp
from tddp.cli import app

TASK = Path(__file__).parents[1] / "data" / "learn-task.yaml"

# (table, column, SQL value, WHERE) of contents no tddp writes.
DAMAGE = {
    "text total_reward": ("episodes", "total_reward", "'lots'", "status = 'done'"),
    "blob total_reward": ("episodes", "total_reward", "x'00ff'", "status = 'done'"),
    "text index": ("episodes", "episode_index", "'seven'", "id = 1"),
    "short state blob": ("observations", "state", "x'0102'", "1"),
    "text state_dim": ("observations", "state_dim", "'one'", "1"),
    "text state": ("observations", "state", "'abc'", "1"),
    "text reward": ("observations", "reward", "'high'", "reward IS NOT NULL"),
    "text plan value": ("plans", "value", "'big'", "1"),
    "garbage planner state": ("states", "data", "x'504b0304deadbeef'", "1"),
}


@pytest.fixture(scope="module")
def gd_task(tmp_path_factory) -> Path:
    """The LWR task planned by gd: learned samples and a planner state to read back."""
    spec = yaml.safe_load(TASK.read_text())
    spec["planner"] = {"plugin": "gd"}
    path = tmp_path_factory.mktemp("task") / "gd-task.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


@pytest.fixture(scope="module")
def learned(tmp_path_factory, gd_task) -> Path:
    path = tmp_path_factory.mktemp("db") / "run.sqlite"
    tddp.learn(tddp.load_task(gd_task), 4, path, progress=False)
    with tddp.Database(path, readonly=True) as db:
        assert db.latest_state("planner") is not None
    return path


def copy(learned: Path, path: Path) -> Path:
    """A whole copy (SQLite's backup: what the WAL holds too)."""
    source, target = sqlite3.connect(learned), sqlite3.connect(path)
    source.backup(target)
    source.close()
    target.close()
    return path


def damaged_copy(learned: Path, tmp_path: Path, kind: str) -> Path:
    path = copy(learned, tmp_path / "damaged.sqlite")
    table, column, value, where = DAMAGE[kind]
    with sqlite3.connect(path) as connection:
        connection.execute(f"UPDATE {table} SET {column} = {value} WHERE {where}")
    connection.close()
    return path


def readers(path: Path, gd_task: Path):
    """Every way tddp reads a database; each must end in a DatabaseError or succeed."""
    task = tddp.load_task(gd_task)

    def read_all():
        with tddp.Database(path, readonly=True) as db:
            for row in db.episodes():
                db.observations(row.id)
                db.plans(row.id)
            db.done_indices()
            db.best_episodes(3)
            db.latest_state("planner")
            for process in task.graph.processes:
                db.samples(list(process.inputs), process.output, list(process.action_slices))

    def resume():
        tddp.learn(task, 6, path, progress=False)

    def export(tmp=path.parent / "out"):
        with tddp.Database(path, readonly=True) as db:
            db.export_json(tmp / "e.json")
            db.export_csv(tmp)

    return {"read": read_all, "learn": resume, "export": export}


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_damaged_contents_give_one_clean_error_in_every_reader(learned, gd_task, tmp_path, kind):
    path = damaged_copy(learned, tmp_path, kind)
    raised = []
    for name, read in readers(path, gd_task).items():
        try:
            read()
        except tddp.DatabaseError as error:
            raised.append(name)
            assert str(path) in str(error), (name, error)
            assert "damaged" in str(error) or "SQLite" in str(error), (name, error)
    assert raised, f"{kind}: no reader noticed"


@pytest.mark.parametrize("kind", ["text total_reward", "short state blob", "garbage planner state"])
def test_the_command_line_reports_damaged_contents_without_a_traceback(
    learned, gd_task, tmp_path, kind
):
    path = damaged_copy(learned, tmp_path, kind)
    runner = CliRunner()
    for args in (
        ["learn", str(gd_task), "-n", "5", "--db", str(path), "-q"],
        ["plan", str(gd_task), "-s", "start", "--state", "[0.1]", "--db", str(path)],
        ["export", str(path), "--json", str(tmp_path / "e.json")],
    ):
        result = runner.invoke(app, args)
        assert result.exception is None or isinstance(result.exception, SystemExit), (
            args,
            result.output,
        )
        assert result.exit_code in (0, 1), (args, result.output)
        if result.exit_code == 1 or args[0] == "learn":  # learn reads every part of it
            assert result.exit_code == 1 and "damaged" in result.output, (args, result.output)


def flip_a_page_byte(path: Path, page: int = 2, offset: int = 100) -> None:
    data = bytearray(path.read_bytes())
    at = (page - 1) * 4096 + offset
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_file_failing_sqlite_checks_is_refused_before_any_write(learned, gd_task, tmp_path):
    path = copy(learned, tmp_path / "flipped.sqlite")
    with sqlite3.connect(path) as connection:  # a rollback-journal file: no WAL beside it
        connection.execute("PRAGMA journal_mode = DELETE")
    connection.close()
    for page in range(2, path.stat().st_size // 4096 + 1):
        flip_a_page_byte(path, page, 8)  # page header bytes: quick_check notices
        with sqlite3.connect(path) as connection:
            problems = connection.execute("PRAGMA quick_check").fetchall()
        connection.close()
        if problems != [("ok",)]:
            break
        flip_a_page_byte(path, page, 8)
    else:
        pytest.skip("no page flip that quick_check notices in this file")
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="integrity_check"):
        tddp.learn(tddp.load_task(gd_task), 6, path, progress=False)
    assert path.read_bytes() == before
    assert not Path(f"{path}-wal").exists()


def test_a_refused_open_of_a_rollback_journal_file_leaves_its_bytes(learned, gd_task, tmp_path):
    path = damaged_copy(learned, tmp_path, "text total_reward")
    with sqlite3.connect(path) as connection:
        connection.execute("PRAGMA journal_mode = DELETE")
    connection.close()
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="damaged"):
        tddp.learn(tddp.load_task(gd_task), 6, path, progress=False)
    assert path.read_bytes() == before  # the header still says rollback journal


def test_a_good_rollback_journal_file_switches_to_wal_at_its_first_write(
    learned, gd_task, tmp_path
):
    path = copy(learned, tmp_path / "journal.sqlite")
    with sqlite3.connect(path) as connection:
        connection.execute("PRAGMA journal_mode = DELETE")
    connection.close()
    with tddp.Database(path, task_name="x") as db:
        assert db.connection.query("PRAGMA journal_mode") == [("delete",)]
        db.finish_episode(db.begin_episode(99, 1), "failed", reason="test")
        assert db.connection.query("PRAGMA journal_mode") == [("wal",)]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(
    table_column=st.sampled_from(
        [
            ("episodes", "total_reward"),
            ("episodes", "seed"),
            ("episodes", "started"),
            ("observations", "state"),
            ("observations", "action"),
            ("observations", "action_dim"),
            ("observations", "reward"),
            ("plans", "seconds"),
            ("plans", "iterations"),
            ("states", "data"),
        ]
    ),  # fmt: skip
    value=st.one_of(
        st.text(max_size=20),
        st.binary(max_size=40),
        st.integers(-(2**63), 2**63 - 1),
        st.floats(allow_nan=False),
        st.none(),
    ),  # fmt: skip
)
def test_hypothesis_any_value_in_any_column_is_read_or_refused_cleanly(
    learned, gd_task, tmp_path, table_column, value
):
    table, column = table_column
    path = copy(learned, tmp_path / "h.sqlite")
    with sqlite3.connect(path) as connection:
        try:
            connection.execute(f"UPDATE {table} SET {column} = ?", (value,))
        except sqlite3.IntegrityError:
            return  # a NOT NULL or CHECK constraint keeps it out: nothing to read
    connection.close()
    for read in readers(path, gd_task).values():
        try:
            read()
        except tddp.DatabaseError:
            pass
        except tddp.TddpError as error:
            # A stored value that is well-typed but wrong for the task (a planner state
            # the planner cannot restore) is the plugin's refusal, also clean.
            assert "plugin" in str(error) or "root seed" in str(error), error


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_learn_refuses_damaged_contents_before_writing_anything(learned, gd_task, tmp_path, kind):
    # Damage in the last episode, which a planner reads only midway through a run.
    path = damaged_copy(learned, tmp_path, kind)
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="damaged"):
        tddp.learn(tddp.load_task(gd_task), 6, path, progress=False)
    assert path.read_bytes() == before


def test_a_stage_name_that_is_not_text_is_refused_on_open_for_writing(learned, tmp_path):
    path = copy(learned, tmp_path / "stage.sqlite")
    with sqlite3.connect(path) as connection:
        connection.execute(
            "UPDATE observations SET stage = x'' WHERE id = (SELECT max(id) FROM observations)"
        )
    connection.close()
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="table 'observations' holds a value"):
        tddp.Database(path, task_name="x")
    assert path.read_bytes() == before
    with tddp.Database(path, readonly=True) as db:  # a reader still gets what is readable
        assert len(db.episodes()) == 4
