"""The SQLite connection of an episode database: queries, read snapshots, write
transactions, the switch to WAL mode, and SQLite's errors translated into ones that name
the file and what to do."""

from __future__ import annotations

import contextlib
import sqlite3
import time
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

from tddp.core.database import paths
from tddp.core.errors import DatabaseError

_BUSY = (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED)


class Connection:
    """One SQLite connection to a database file, checked before SQLite opens it.

    ``readonly=True`` opens the file in SQLite's mode ``ro``: nothing is written, a
    missing file is an error. ``timeout`` (seconds) is how long a statement waits for
    another connection's lock. [`tddp.Database`][tddp.Database] owns one.
    """

    def __init__(self, path, readonly: bool = False, timeout: float = 30.0):
        self.path = Path(path)
        self.readonly = bool(readonly)
        self.timeout = float(timeout)
        self.wal_pending = False  # switch to WAL mode at the first write
        self.exists = paths.inspect(self.path, self.readonly)
        if not self.exists:
            if self.readonly:
                raise DatabaseError(
                    f"the database {self.path} does not exist (readonly=True never creates one)."
                )
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as error:
                raise DatabaseError(
                    f"cannot create the directory {self.path.parent} for the database "
                    f"{self.path}: {error}. Pass a path in a writable directory."
                ) from None
        mode = "ro" if self.readonly else ("rw" if self.exists else "rwc")
        # A read-only connection to a WAL database makes -wal and -shm files that only a
        # writing connection removes; when none were there, close() tidies them away.
        self._tidy = self.readonly and not any(
            self.path.with_name(self.path.name + suffix).exists() for suffix in ("-wal", "-shm")
        )
        uri = f"{self.path.resolve().as_uri()}?mode={mode}"
        self._sqlite: sqlite3.Connection | None = None
        with self.translated("opening it"):
            self._sqlite = sqlite3.connect(
                uri, uri=True, timeout=self.timeout, isolation_level=None
            )

    # -- reading ---------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether `close` was called."""
        return self._sqlite is None

    def _open(self) -> sqlite3.Connection:
        if self._sqlite is None:
            raise DatabaseError(f"the database {self.path} is closed")
        return self._sqlite

    def query(self, sql: str, parameters: Sequence = (), action: str = "reading") -> list[tuple]:
        """The rows of one SQL statement; SQLite's errors become DatabaseErrors."""
        connection = self._open()
        with self.translated(action):
            return connection.execute(sql, parameters).fetchall()

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[None]:
        """Every `query` inside reads one snapshot of the file (one read transaction)."""
        connection = self._open()
        if connection.in_transaction:
            yield
            return
        with self.translated("reading"):
            connection.execute("BEGIN")
        try:
            yield
        finally:
            if connection.in_transaction:
                with self.translated("reading"):
                    connection.execute("COMMIT")

    # -- writing ---------------------------------------------------------------------------

    def writable(self, action: str) -> None:
        """Raise a DatabaseError naming ``action`` when this connection may not write."""
        self._open()
        if self.readonly:
            raise DatabaseError(
                f"cannot {action}: the database {self.path} was opened with readonly=True"
            )

    @contextlib.contextmanager
    def transaction(self, action: str = "writing") -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT``, yielding the SQLite connection to write with.

        Rolled back on any exception; SQLite's errors inside become DatabaseErrors that
        name ``action``. The first write switches a file still in rollback-journal mode to
        WAL mode (see `use_wal`).
        """
        connection = self._open()
        if self.wal_pending:
            self.switch_to_wal(action)
        with self.translated(action):
            connection.execute("BEGIN IMMEDIATE")
        try:
            with self.translated(action):
                yield connection
                connection.execute("COMMIT")
        except BaseException:
            if connection.in_transaction:
                connection.execute("ROLLBACK")
            raise

    def prepare_writes(self, switch_now: bool) -> None:
        """Settings of a connection that writes: foreign keys, ``synchronous=FULL``, WAL.

        An existing file switches to WAL (which rewrites two header bytes) only at its
        first write, so that a run refused after opening it leaves its bytes as they were;
        ``switch_now`` switches a file this connection has just created at once.
        """
        with self.translated("opening it"):
            self._open().execute("PRAGMA foreign_keys = ON")
            # FULL: a committed episode survives a power cut too, at one fsync per episode.
            self._open().execute("PRAGMA synchronous = FULL")
        self.wal_pending = True
        if switch_now:
            self.switch_to_wal("opening it")

    def switch_to_wal(self, action: str) -> None:
        """``PRAGMA journal_mode = WAL``, waiting up to ``timeout`` for other connections.

        The switch takes a write lock while it holds a read lock. When another connection
        holds the write lock (another process creating the schema, beginning an episode or
        switching too), SQLite does not wait with its busy handler, which would deadlock,
        but fails at once with SQLITE_BUSY and releases the read lock. So the switch is
        retried here until ``timeout``, as every other statement waits.
        """
        connection = self._open()
        deadline = time.monotonic() + self.timeout
        delay = 0.001
        while True:
            try:
                mode = connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                break
            except sqlite3.Error as error:
                busy = getattr(error, "sqlite_errorcode", 0) & 0xFF in _BUSY
                if not busy or time.monotonic() + delay > deadline:
                    raise self.error(error, action) from error
                time.sleep(delay)
                delay = min(2 * delay, 0.05)
        self.wal_pending = False
        if str(mode).lower() != "wal":
            warnings.warn(
                f"{self.path}: SQLite could not switch to WAL mode (it is in {mode!r} "
                "mode); readers will wait for writers.",
                stacklevel=4,
            )

    # -- errors ----------------------------------------------------------------------------

    @contextlib.contextmanager
    def translated(self, action: str) -> Iterator[None]:
        """Turn sqlite3's errors into DatabaseErrors that name the file and what to do."""
        try:
            yield
        except sqlite3.Error as error:
            raise self.error(error, action) from error

    def error(self, error: sqlite3.Error, action: str) -> DatabaseError:
        """The DatabaseError for an SQLite error met while doing ``action``."""
        extended = getattr(error, "sqlite_errorcode", 0)
        code = extended & 0xFF
        path, name = self.path, self.path.name
        if extended == getattr(sqlite3, "SQLITE_READONLY_ROLLBACK", 776):
            advice = (
                f"{path} has an interrupted write in {name}-journal (a hot journal), which "
                "a reader does not roll back; it was left untouched. Open it once for "
                "writing (tddp learn on it does) to roll the write back, then read it."
            )
        elif code in _BUSY:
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

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Close the connection (idempotent)."""
        if self._sqlite is None:
            return
        self._sqlite.close()
        self._sqlite = None
        if self._tidy:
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

    def __repr__(self) -> str:
        state = "closed" if self.closed else ("read-only" if self.readonly else "open")
        return f"Connection({str(self.path)!r}, {state})"
