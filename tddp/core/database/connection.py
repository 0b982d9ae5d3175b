"""Opening an episode database: file checks, schema creation and version checks, the
translation of SQLite's errors into ones that name the file and what to do, transactions
and closing."""

from __future__ import annotations

import contextlib
import sqlite3
import time
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Self

from tddp.core.database.schema import (
    CONTENT_CHECKS,
    SCHEMA,
    SCHEMA_VERSION,
    SQLITE_HEADER,
    TABLES,
)
from tddp.core.errors import DatabaseError


class Connection:
    """The SQLite connection of a [`tddp.core.database.Database`][tddp.Database] and its checks."""

    path: Path
    readonly: bool
    timeout: float
    _connection: sqlite3.Connection | None
    _buffers: dict  # episode id -> what it recorded so far (cleared on close)
    _wal_pending: bool = False

    # -- opening ---------------------------------------------------------------------------

    def _connect(self) -> sqlite3.Connection:
        path = self.path
        try:
            size = path.stat().st_size
            exists = True
        except FileNotFoundError:
            exists = False
        except NotADirectoryError:
            raise DatabaseError(
                f"cannot open the database {path}: a parent of it is a file, not a directory. "
                "Pass a path inside a directory."
            ) from None
        except OSError as error:
            raise DatabaseError(f"cannot access the database {path}: {error}") from None
        if exists and path.is_dir():
            raise DatabaseError(
                f"{path} is a directory, not a database file. Pass a file path such as "
                f"{path / 'episodes.sqlite'}."
            )
        if exists and size > 0:
            try:
                with open(path, "rb") as file:
                    header = file.read(len(SQLITE_HEADER))
            except OSError as error:
                raise DatabaseError(f"cannot read the database {path}: {error}") from None
            if header != SQLITE_HEADER:
                raise DatabaseError(
                    f"{path} is not an SQLite database (its first bytes are {header[:16]!r}); "
                    "it was left untouched. Move it aside or pass another path."
                )
        if not exists:
            if self.readonly:
                raise DatabaseError(
                    f"the database {path} does not exist (readonly=True never creates one)."
                )
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as error:
                raise DatabaseError(
                    f"cannot create the directory {path.parent} for the database {path}: "
                    f"{error}. Pass a path in a writable directory."
                ) from None
        mode = "ro" if self.readonly else ("rw" if exists else "rwc")
        # A read-only connection to a WAL database makes -wal and -shm files that only a
        # writing connection removes; when none were there, close() tidies them away.
        self._tidy = self.readonly and not any(
            path.with_name(path.name + suffix).exists() for suffix in ("-wal", "-shm")
        )
        uri = f"{path.resolve().as_uri()}?mode={mode}"
        with self._translated("opening it"):
            return sqlite3.connect(uri, uri=True, timeout=self.timeout, isolation_level=None)

    def _prepare(self, task_name: str | None, task_hash: str | None, reuse: bool) -> None:
        created = False
        with self._translated("opening it"):
            tables = self._tables()
            if tables and not self.readonly:
                self._check_integrity()
            if not tables:
                if self.readonly:
                    raise DatabaseError(
                        f"{self.path} is an empty SQLite database, not a tddp database; "
                        "open it without readonly=True to create the tables."
                    )
                self._create_schema(task_name, task_hash)
                tables = self._tables()
                created = True
            if "meta" not in tables:
                raise DatabaseError(
                    f"{self.path} is an SQLite database but not a tddp database (it has tables "
                    f"{sorted(tables)} and no 'meta' table); it was left untouched. "
                    "Pass another path."
                )
            meta = dict(self._connection.execute("SELECT key, value FROM meta"))
            self._check_version(meta.get("schema_version"))
            if missing := TABLES - tables:
                raise DatabaseError(
                    f"{self.path} lacks the tables {sorted(missing)} of schema version "
                    f"{SCHEMA_VERSION}; the database is damaged."
                )
            if not self.readonly and not created:
                self._check_contents()
            stored_name, stored_hash = meta.get("task_name"), meta.get("task_hash")
            if task_hash is not None and stored_hash is not None and task_hash != stored_hash:
                if not reuse:
                    raise DatabaseError(
                        f"{self.path} holds episodes of another task: it was created for task "
                        f"{stored_name!r} (hash {stored_hash}), but this task is {task_name!r} "
                        f"(hash {task_hash}). Pass reuse=True (command line: --reuse-db) to use "
                        "it anyway, or choose another database path."
                    )
            if task_hash is not None and stored_hash is None and not self.readonly:
                with self._transaction():
                    self._connection.executemany(
                        "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                        [("task_name", task_name), ("task_hash", task_hash)],
                    )
                stored_name, stored_hash = task_name, task_hash
            self.created_task_name, self.created_task_hash = stored_name, stored_hash
            if task_hash is None and task_name in (None, stored_name):
                task_name, task_hash = stored_name, stored_hash
            self.task_name, self.task_hash = task_name, task_hash
            if not self.readonly:
                self._connection.execute("PRAGMA foreign_keys = ON")
                # FULL: a committed episode survives a power cut too, at one fsync per episode.
                self._connection.execute("PRAGMA synchronous = FULL")
                # An existing file switches to WAL (which rewrites its header) only when
                # something is first written, so that a run refused after opening it (a
                # damaged row, another task's samples) leaves its bytes as they were.
                self._wal_pending = True
                if created:
                    self._switch_to_wal()

    def _switch_to_wal(self) -> None:
        self._wal_pending = False
        mode = self._connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if str(mode).lower() != "wal":
            warnings.warn(
                f"{self.path}: SQLite could not switch to WAL mode (it is in {mode!r} "
                "mode); readers will wait for writers.",
                stacklevel=4,
            )

    def _check_integrity(self) -> None:
        """Refuse to write into a file SQLite finds damaged, before anything is written.

        ``PRAGMA quick_check`` reads every page once (milliseconds per megabyte) but skips
        the index-to-table cross checks of ``integrity_check``; it finds what a byte flip
        in a page does.
        """
        rows = self._connection.execute("PRAGMA quick_check(5)").fetchall()
        problems = [str(row[0]) for row in rows]
        if problems != ["ok"]:
            raise DatabaseError(
                f"{self.path} is damaged (SQLite's quick_check: {'; '.join(problems)}); it was "
                "left untouched and nothing will be added to it. Export what is readable with "
                "`tddp export`, or pass another path."
            )

    def _check_contents(self) -> None:
        """Refuse, before anything is written, rows whose types no tddp writes.

        The readers check every value they read, but a run reads some rows only midway
        (a planner reading a past episode), after it has begun writing; one SQL pass per
        table over the column types and blob lengths (no blob is read) finds them first.
        """
        for table, where in CONTENT_CHECKS.items():
            row = self._connection.execute(
                f"SELECT rowid FROM {table} WHERE {where} LIMIT 1"
            ).fetchone()
            if row is not None:
                raise DatabaseError(
                    f"{self.path}: row {row[0]} of table {table!r} holds a value no tddp "
                    "writes (a wrong type, or a vector blob of the wrong length); the "
                    "database is damaged. It was left untouched; export what is readable "
                    "with `tddp export`, or pass another path."
                )

    def _tables(self) -> set[str]:
        rows = self._connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        return {name for (name,) in rows} - {"sqlite_sequence"}

    def _create_schema(self, task_name: str | None, task_hash: str | None) -> None:
        # The schema is created in one transaction before switching to WAL, so a process
        # opening the file meanwhile sees either an empty database or the whole schema.
        with self._transaction():
            if self._tables():
                return  # another process created it first
            for statement in SCHEMA:
                self._connection.execute(statement)
            self._connection.executemany(
                "INSERT INTO meta (key, value) VALUES (?, ?)",
                [
                    ("schema_version", str(SCHEMA_VERSION)),
                    ("task_name", task_name),
                    ("task_hash", task_hash),
                    ("created", repr(time.time())),
                ],
            )

    def _check_version(self, stored: str | None) -> None:
        try:
            version = int(stored)
        except (TypeError, ValueError):
            raise DatabaseError(
                f"{self.path} has an unknown schema version {stored!r}; this tddp reads "
                f"version {SCHEMA_VERSION}. It was left untouched; pass another path."
            ) from None
        if version > SCHEMA_VERSION:
            raise DatabaseError(
                f"{self.path} was written by a newer tddp (schema version {version}; this tddp "
                f"reads version {SCHEMA_VERSION}). Upgrade tddp to open it."
            )
        if version != SCHEMA_VERSION:
            raise DatabaseError(
                f"{self.path} has schema version {version}, which this tddp (version "
                f"{SCHEMA_VERSION}) does not read. Export it with the tddp that wrote it, or "
                "pass another path."
            )

    # -- errors and transactions -----------------------------------------------------------

    @contextlib.contextmanager
    def _translated(self, action: str) -> Iterator[None]:
        """Turn sqlite3's errors into DatabaseErrors that name the file and what to do."""
        try:
            yield
        except sqlite3.Error as error:
            raise self._error(error, action) from error

    def _error(self, error: sqlite3.Error, action: str) -> DatabaseError:
        code = getattr(error, "sqlite_errorcode", 0) & 0xFF
        path, name = self.path, self.path.name
        if code in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED):
            advice = (
                f"{path} is locked by another connection (waited {self.timeout:g} s while "
                f"{action}). Close the other program using it, or pass a larger timeout."
            )
        elif code == sqlite3.SQLITE_READONLY:
            advice = (
                f"cannot write {path} while {action}: the file or its directory is read-only. "
                "Make them writable, or open it with readonly=True to only read."
            )
        elif code in (sqlite3.SQLITE_CANTOPEN, sqlite3.SQLITE_PERM, sqlite3.SQLITE_AUTH):
            advice = (
                f"cannot open {path} ({action}): check that its directory exists and is "
                f"writable (SQLite keeps {name}-wal and {name}-shm beside it)."
            )
        elif code in (sqlite3.SQLITE_NOTADB, sqlite3.SQLITE_CORRUPT):
            advice = (
                f"{path} is damaged or not an SQLite database; it was left untouched. "
                "Move it aside or pass another path."
            )
        elif code == sqlite3.SQLITE_FULL:
            advice = f"the disk holding {path} is full ({action}). Free space and retry."
        else:
            advice = f"SQLite failed on {path} while {action}."
        return DatabaseError(f"{advice} (SQLite: {error})")

    def _query(self, sql: str, parameters: Sequence = ()) -> list[tuple]:
        with self._translated("reading"):
            return self._db.execute(sql, parameters).fetchall()

    @property
    def _db(self) -> sqlite3.Connection:
        if self._connection is None:
            raise DatabaseError(f"the database {self.path} is closed")
        return self._connection

    def _writable(self, action: str) -> sqlite3.Connection:
        connection = self._db
        if self.readonly:
            raise DatabaseError(
                f"cannot {action}: the database {self.path} was opened with readonly=True"
            )
        return connection

    @contextlib.contextmanager
    def _transaction(self, action: str = "writing") -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT``; rolled back on any exception."""
        connection = self._db
        with self._translated(action):
            if self._wal_pending:
                self._switch_to_wal()
            connection.execute("BEGIN IMMEDIATE")
        try:
            yield connection
            with self._translated(action):
                connection.execute("COMMIT")
        except BaseException:
            if connection.in_transaction:
                connection.execute("ROLLBACK")
            raise

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Close the file. Episodes begun and not finished stay ``running`` (redone on resume)."""
        if self._connection is not None:
            self._connection.close()
            self._connection = None
            self._buffers.clear()
            if getattr(self, "_tidy", False):
                self._remove_wal_files()

    def _remove_wal_files(self) -> None:
        """Let SQLite itself remove the -wal/-shm files a read-only connection left.

        The last connection to close removes them when it may write; one short writable
        connection does that, and leaves them to any other connection still open.
        """
        if not any(self.path.with_name(self.path.name + s).exists() for s in ("-wal", "-shm")):
            return
        with contextlib.suppress(sqlite3.Error, OSError):
            connection = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=rw", uri=True)
            try:
                connection.execute("PRAGMA schema_version").fetchone()
            finally:
                connection.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._connection is None else ("read-only" if self.readonly else "open")
        task_name = getattr(self, "task_name", None)
        return f"Database({str(self.path)!r}, task_name={task_name!r}, {state})"
