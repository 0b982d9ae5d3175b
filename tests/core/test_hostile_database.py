"""Damaged contents inside a valid SQLite file: every reader (learn, plan, export, the
samples, the planner state) raises the one DatabaseError naming the row; a file failing
SQLite's quick_check is refused before anything is written; a refused open of a
rollback-journal file leaves its bytes as they were."""

from __future__ import annotations

import os
import sqlite3
import stat
import subprocess
import sys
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


# -- data safety: the database, devices and the files beside it ----------------------------


@pytest.fixture(autouse=True)
def dev_null_stays_a_device():
    """No test here may leave /dev/null broken, or a /dev/null-journal beside it."""
    journal = Path("/dev/null-journal")
    existed = journal.exists()  # another program may have left one
    yield
    if Path("/dev/null").exists():
        assert stat.S_ISCHR(os.stat("/dev/null").st_mode), "/dev/null is not a device any more"
        assert existed or not journal.exists()


def special_file(directory: Path, kind: str) -> Path:
    """A named pipe, or (as root) a device node like /dev/null, made inside ``directory``."""
    path = directory / kind
    if kind == "fifo":
        os.mkfifo(path)
    else:
        if os.geteuid() != 0:
            pytest.skip("making a device node needs root")
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # what /dev/null is
    return path


def is_special(path: Path) -> bool:
    mode = os.lstat(path).st_mode
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


def export(*args: str):
    return CliRunner().invoke(app, ["export", *args])


def journal_mode(path: Path, mode: str) -> Path:
    with sqlite3.connect(path) as connection:
        connection.execute(f"PRAGMA journal_mode = {mode}")
    connection.close()
    return path


@pytest.mark.parametrize(
    "target", ["same", "relative", "symlink", "hard link", "-wal", "-shm", "-journal"]
)
def test_an_export_never_writes_over_its_own_database(learned, tmp_path, monkeypatch, target):
    path = journal_mode(copy(learned, tmp_path / "d.sqlite"), "DELETE")
    monkeypatch.chdir(tmp_path)
    output = {"same": str(path), "relative": "./d.sqlite"}.get(target, f"d.sqlite{target}")
    if target == "symlink":
        output = "link.json"
        os.symlink(path, output)
    elif target == "hard link":
        output = "copy.sqlite"
        os.link(path, output)
    before = path.read_bytes()
    result = export(str(path), "--json", output)
    assert result.exit_code == 1, result.output
    assert "which the export would replace" in result.output, result.output
    assert path.read_bytes() == before
    if target.startswith("-"):
        assert not Path(f"d.sqlite{target}").exists()
    with pytest.raises(tddp.DatabaseError, match="the database itself"):
        with tddp.Database(path, readonly=True) as db:
            db.export_json(tmp_path / "." / "d.sqlite")


def test_a_csv_export_never_writes_over_a_database_named_like_its_files(learned, tmp_path):
    path = journal_mode(copy(learned, tmp_path / "episodes.csv"), "DELETE")
    before = path.read_bytes()
    result = export(str(path), "--csv", str(tmp_path))
    assert result.exit_code == 1 and "the database itself" in result.output, result.output
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.csv"]


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_an_export_never_replaces_a_special_file(learned, tmp_path, kind):
    special = special_file(tmp_path, kind)
    result = export(str(learned), "--json", str(special))
    assert result.exit_code == 1 and "not a regular file" in result.output, result.output
    assert is_special(special)
    csv_folder = tmp_path / "csv"
    csv_folder.mkdir()
    os.mkfifo(csv_folder / "plans.csv")
    result = export(str(learned), "--csv", str(csv_folder))
    assert result.exit_code == 1 and "not a regular file" in result.output, result.output
    assert is_special(csv_folder / "plans.csv")
    assert sorted(p.name for p in csv_folder.iterdir()) == ["plans.csv"]  # nothing written


def test_an_export_to_dev_null_does_not_rename_anything_over_it(learned, monkeypatch):
    # os.replace is stubbed, so the old behaviour (a regular file renamed over /dev/null)
    # shows as a call instead of breaking the machine.
    replaced = []
    monkeypatch.setattr(os, "replace", lambda source, target: replaced.append(str(target)))
    result = export(str(learned), "--json", "/dev/null")
    assert replaced == []
    assert result.exit_code == 1 and "/dev/null" in result.output, result.output


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_atomic_writes_refuse_a_special_file(tmp_path, kind):
    from tddp.core.files import atomic_open

    special = special_file(tmp_path, kind)
    with pytest.raises(tddp.TddpError, match="not a regular file"):
        with atomic_open(special) as handle:
            handle.write("x")
    assert is_special(special)
    assert sorted(p.name for p in tmp_path.iterdir()) == [kind]


@pytest.mark.parametrize("readonly", [False, True])
@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_database_on_a_special_file_is_refused_before_sqlite_opens_it(tmp_path, kind, readonly):
    special = special_file(tmp_path, kind)
    with pytest.raises(tddp.DatabaseError, match="not a regular file"):
        tddp.Database(special, task_name="x", readonly=readonly)
    assert sorted(p.name for p in tmp_path.iterdir()) == [kind]  # no -journal beside it
    assert is_special(special)


def test_a_database_truncated_by_one_byte_is_refused_before_learn_writes(
    learned, gd_task, tmp_path
):
    path = journal_mode(copy(learned, tmp_path / "cut.sqlite"), "DELETE")
    with open(path, "r+b") as file:
        file.truncate(path.stat().st_size - 1)
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="not a whole number of its 4096-byte pages"):
        tddp.learn(tddp.load_task(gd_task), 6, path, progress=False)
    assert path.read_bytes() == before
    with tddp.Database(path, readonly=True) as db:  # a reader still gets what is readable
        assert len(db.episodes()) == 4


def test_a_changed_byte_that_only_integrity_check_sees_is_refused(learned, gd_task, tmp_path):
    """A byte of an index changed: quick_check passes, integrity_check does not."""
    path = journal_mode(copy(learned, tmp_path / "index.sqlite"), "DELETE")
    with sqlite3.connect(path) as connection:
        (root,) = connection.execute(
            "SELECT rootpage FROM sqlite_master WHERE name = 'episodes_by_reward'"
        ).fetchone()
    connection.close()
    original = path.read_bytes()
    for offset in range(root * 4096 - 1, root * 4096 - 200, -1):  # the page's last cells
        data = bytearray(original)
        data[offset] ^= 0x01
        path.write_bytes(bytes(data))
        with sqlite3.connect(path) as connection:
            quick = connection.execute("PRAGMA quick_check").fetchall()
            full = connection.execute("PRAGMA integrity_check").fetchall()
        connection.close()
        if quick == [("ok",)] and full != [("ok",)]:
            break
    else:
        pytest.fail("no byte of the index that integrity_check alone notices")
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="integrity_check"):
        tddp.learn(tddp.load_task(gd_task), 6, path, progress=False)
    assert path.read_bytes() == before


def hot_journal(path: Path) -> None:
    """Leave ``path`` with the journal of a write that a killed process did not finish."""
    child = os.fork()
    if child == 0:  # pragma: no cover - the child exits without cleaning up
        connection = sqlite3.connect(path, isolation_level=None)
        connection.execute("PRAGMA cache_size = 1")
        connection.execute("BEGIN")
        for _ in range(200):
            connection.execute(
                "INSERT INTO meta (key, value) VALUES (randomblob(8), ?)", ("x" * 500,)
            )
        os._exit(0)
    os.waitpid(child, 0)
    assert Path(f"{path}-journal").stat().st_size > 0


READS = ["plan --db", "learn --warm-start"]
CASES = ["empty file", "null task_hash", "stray journal", "stray wal", "hot journal"]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("reader", READS)
def test_a_command_that_reads_a_database_never_writes_it(learned, gd_task, tmp_path, reader, case):
    folder = tmp_path / "read"
    folder.mkdir()
    path = folder / "r.sqlite"
    if case == "empty file":
        path.touch()
    else:
        copy(learned, path)
        journal_mode(path, "WAL" if case == "stray wal" else "DELETE")
    if case == "null task_hash":
        with sqlite3.connect(path) as connection:
            connection.execute("UPDATE meta SET value = NULL WHERE key = 'task_hash'")
        connection.close()
    elif case == "stray journal":
        Path(f"{path}-journal").write_bytes(b"")  # not hot: a writer would delete it
    elif case == "stray wal":
        Path(f"{path}-wal").write_bytes(b"")  # a writer would delete it when it closes
    elif case == "hot journal":
        hot_journal(path)
    files = {p.name: p.read_bytes() for p in folder.iterdir()}
    args = {
        "plan --db": ["plan", str(gd_task), "-s", "start", "--state", "[0.1]", "--db", str(path)],
        "learn --warm-start": ["learn", str(gd_task), "-n", "1", "-q", "--db",
                               str(tmp_path / "run.sqlite"), "--warm-start", str(path)],
    }[reader]  # fmt: skip
    result = CliRunner().invoke(app, args)
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    after.pop("r.sqlite-shm", None)  # SQLite's shared-memory index of a WAL file: no data
    assert after == files, (case, result.output)
    assert isinstance(result.exception, SystemExit | None), result.output
    if case in ("empty file", "hot journal"):
        assert result.exit_code == 1, result.output
        assert ("not a tddp database" if case == "empty file" else "hot journal") in (result.output)
    else:
        assert result.exit_code == 0, result.output


def test_every_reader_refuses_a_meta_value_that_is_not_text(learned, gd_task, tmp_path):
    path = copy(learned, tmp_path / "meta.sqlite")
    with sqlite3.connect(path) as connection:
        connection.execute("UPDATE meta SET value = x'00ff' WHERE key = 'task_name'")
    connection.close()
    runner = CliRunner()
    for args in (
        ["export", str(path), "--json", str(tmp_path / "e.json")],
        ["plan", str(gd_task), "-s", "start", "--state", "[0.1]", "--db", str(path)],
        ["learn", str(gd_task), "-n", "5", "-q", "--db", str(path)],
    ):
        result = runner.invoke(app, args)
        assert isinstance(result.exception, SystemExit | None), (args, result.exception)
        assert result.exit_code == 1, (args, result.output)
        assert "table 'meta', key 'task_name'" in result.output, (args, result.output)
        assert "damaged" in result.output, (args, result.output)


@pytest.mark.parametrize("stdout", ["a file", "a pipe"])
def test_learn_refuses_its_own_standard_output_as_the_database(gd_task, tmp_path, stdout):
    # Redirected to a file, /dev/stdout is a regular file, which the run wrote its
    # database into, the summary line then overwrote, and the final table's re-read
    # failed with a traceback.
    command = [sys.executable, "-m", "tddp.cli", "learn", str(gd_task), "-n", "1", "-q"]
    output = tmp_path / "out.txt"
    with open(output, "wb") as handle:
        result = subprocess.run(
            [*command, "--db", "/dev/stdout"],
            stdout=handle if stdout == "a file" else subprocess.PIPE,
            stderr=subprocess.PIPE,
            timeout=300,
        )
    errors = result.stderr.decode()
    assert result.returncode == 1, errors
    assert "Traceback" not in errors and len(errors.strip().splitlines()) == 1, errors
    assert "/dev/stdout" in errors
    assert not output.read_bytes().startswith(b"SQLite format 3")
