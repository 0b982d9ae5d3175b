"""Opening an episode database: the schema created or checked, its version and ``meta``
read and type-checked, the whole file checked before anything is written, and the task
recorded or compared."""

from __future__ import annotations

import time
from dataclasses import dataclass

from tddp.core.database.connection import Connection
from tddp.core.database.records import damaged
from tddp.core.database.schema import CONTENT_CHECKS, SCHEMA, SCHEMA_VERSION, TABLES
from tddp.core.errors import DatabaseError

OPENING = "opening it"


@dataclass(frozen=True)
class Tasks:
    """The task that created the file (``meta``) and the one this handle writes as."""

    created_name: str | None
    created_hash: str | None
    name: str | None
    hash: str | None


def prepare(
    connection: Connection, task_name: str | None, task_hash: str | None, reuse: bool
) -> Tasks:
    """Check (or create) the schema of an opened file; return the tasks it records."""
    path = connection.path
    tables = _tables(connection)
    created = False
    if tables and not connection.readonly:
        check_integrity(connection)
    if not tables:
        if connection.readonly:
            raise DatabaseError(
                f"{path} is an empty SQLite database, not a tddp database; open it without "
                "readonly=True to create the tables."
            )
        created = _create_schema(connection, task_name, task_hash)
        tables = _tables(connection)
    if "meta" not in tables:
        raise DatabaseError(
            f"{path} is an SQLite database but not a tddp database (it has tables "
            f"{sorted(tables)} and no 'meta' table); it was left untouched. Pass another path."
        )
    meta = read_meta(connection)
    _check_version(connection, meta.get("schema_version"))
    if missing := TABLES - tables:
        raise DatabaseError(
            f"{path} lacks the tables {sorted(missing)} of schema version {SCHEMA_VERSION}; "
            "the database is damaged."
        )
    if not connection.readonly and not created:
        check_contents(connection)
    stored_name, stored_hash = meta.get("task_name"), meta.get("task_hash")
    if task_hash is not None and stored_hash is not None and task_hash != stored_hash:
        if not reuse:
            raise DatabaseError(
                f"{path} holds episodes of another task: it was created for task "
                f"{stored_name!r} (hash {stored_hash}), but this task is {task_name!r} (hash "
                f"{task_hash}). Pass reuse=True (command line: --reuse-db) to use it anyway, "
                "or choose another database path."
            )
    if task_hash is not None and stored_hash is None and not connection.readonly:
        with connection.transaction(OPENING) as sql:
            sql.executemany(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                [("task_name", task_name), ("task_hash", task_hash)],
            )
        stored_name, stored_hash = task_name, task_hash
    if task_hash is None and task_name in (None, stored_name):
        task_name, task_hash = stored_name, stored_hash
    if not connection.readonly:
        connection.prepare_writes(switch_now=created)
    return Tasks(stored_name, stored_hash, task_name, task_hash)


def read_meta(connection: Connection) -> dict[str, str | None]:
    """The ``meta`` table, each value checked to be text (or NULL)."""
    meta = {}
    for key, value in connection.query("SELECT key, value FROM meta", action=OPENING):
        if not isinstance(key, str) or not (value is None or isinstance(value, str)):
            wrong = key if not isinstance(key, str) else value
            raise damaged(
                f"{connection.path}, table 'meta', key {key!r}",
                f"it holds {wrong!r} ({type(wrong).__name__}), not text",
            )
        meta[key] = value
    return meta


def check_integrity(connection: Connection) -> None:
    """Refuse to write into a file SQLite finds damaged, before anything is written.

    ``PRAGMA integrity_check`` reads every page and checks every index against its table
    (milliseconds per megabyte); ``quick_check`` skips the index checks and passes files
    whose content a changed byte has silently altered. A file that is not a whole number
    of pages was already refused before SQLite opened it.
    """
    rows = connection.query("PRAGMA integrity_check(5)", action=OPENING)
    lines = [line for row in rows for line in str(row[0]).splitlines()]
    problems = [line for line in lines if not line.startswith("*** in database")]
    if problems != ["ok"]:
        raise DatabaseError(
            f"{connection.path} is damaged (SQLite's integrity_check: {'; '.join(problems)}); "
            "it was left untouched and nothing will be added to it. Export what is readable "
            "with `tddp export`, or pass another path."
        )


def check_contents(connection: Connection) -> None:
    """Refuse, before anything is written, rows whose types no tddp writes.

    The readers check every value they read, but a run reads some rows only midway (a
    planner reading a past episode), after it has begun writing; one SQL pass per table
    over the column types and blob lengths (no blob is read) finds them first.
    """
    for table, where in CONTENT_CHECKS.items():
        rows = connection.query(f"SELECT rowid FROM {table} WHERE {where} LIMIT 1", action=OPENING)
        if rows:
            raise DatabaseError(
                f"{connection.path}: row {rows[0][0]} of table {table!r} holds a value no tddp "
                "writes (a wrong type, or a vector blob of the wrong length); the database is "
                "damaged. It was left untouched; export what is readable with `tddp export`, "
                "or pass another path."
            )


def _tables(connection: Connection) -> set[str]:
    rows = connection.query("SELECT name FROM sqlite_master WHERE type = 'table'", action=OPENING)
    return {name for (name,) in rows} - {"sqlite_sequence"}


def _create_schema(connection: Connection, task_name: str | None, task_hash: str | None) -> bool:
    """Create the tables in one transaction; False when another process created them first.

    A process opening the file meanwhile sees either an empty database or the whole schema.
    """
    with connection.transaction(OPENING) as sql:
        if _tables(connection):
            return False
        for statement in SCHEMA:
            sql.execute(statement)
        sql.executemany(
            "INSERT INTO meta (key, value) VALUES (?, ?)",
            [
                ("schema_version", str(SCHEMA_VERSION)),
                ("task_name", task_name),
                ("task_hash", task_hash),
                ("created", repr(time.time())),
            ],
        )
    return True


def _check_version(connection: Connection, stored: str | None) -> None:
    path = connection.path
    try:
        version = int(stored)
    except (TypeError, ValueError):
        raise DatabaseError(
            f"{path} has an unknown schema version {stored!r}; this tddp reads version "
            f"{SCHEMA_VERSION}. It was left untouched; pass another path."
        ) from None
    if version > SCHEMA_VERSION:
        raise DatabaseError(
            f"{path} was written by a newer tddp (schema version {version}; this tddp reads "
            f"version {SCHEMA_VERSION}). Upgrade tddp to open it."
        )
    if version != SCHEMA_VERSION:
        raise DatabaseError(
            f"{path} has schema version {version}, which this tddp (version "
            f"{SCHEMA_VERSION}) does not read. Export it with the tddp that wrote it, or pass "
            "another path."
        )
