"""The episode database: every observed state, action, reward and plan, durable on disk.

This is the "database" of the paper (Sec. II-E, II-F): PlanGD's initial guess and the
reference-state updates draw action samples from it, and the process models learn from the
(inputs, outputs) samples it holds. It is one SQLite file (standard-library ``sqlite3``) in
WAL mode, so several processes may read and write it at once.

Durability: :meth:`Database.begin_episode` commits a ``running`` row; observations and plans
are buffered in memory; :meth:`Database.finish_episode` writes them together with the final
status in one ``BEGIN IMMEDIATE`` transaction. A process killed at any point therefore leaves
either a finished episode with all its records or a ``running`` row with none, and
``begin_episode`` on that index deletes the row and starts the episode over.

Vectors are stored as little-endian float64 BLOBs with their dimension, so reading them back
gives bitwise-identical arrays. Schema and guarantees: ``docs/database.md``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import sqlite3
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tddp.core import layout
from tddp.core.errors import DatabaseError

SCHEMA_VERSION = 2
SQLITE_HEADER = b"SQLite format 3\x00"
STATUSES = ("running", "done", "failed")
FINISHED = ("done", "failed")
_VECTOR_DTYPE = np.dtype("<f8")
_INT64 = (-(2**63), 2**63 - 1)

_SCHEMA = (
    """CREATE TABLE meta (
        key   TEXT PRIMARY KEY,
        value TEXT
    )""",
    """CREATE TABLE episodes (
        id            INTEGER PRIMARY KEY AUTOINCREMENT,
        episode_index INTEGER NOT NULL UNIQUE,
        task_name     TEXT,
        task_hash     TEXT,
        seed          INTEGER NOT NULL,
        status        TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed')),
        reason        TEXT,
        total_reward  REAL,
        started       REAL NOT NULL,
        ended         REAL
    )""",
    "CREATE INDEX episodes_by_reward ON episodes (status, total_reward)",
    """CREATE TABLE observations (
        id         INTEGER PRIMARY KEY,
        episode    INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        stage      TEXT NOT NULL,
        state_dim  INTEGER NOT NULL,
        state      BLOB NOT NULL,
        action_dim INTEGER,
        action     BLOB,
        reward     REAL,
        UNIQUE (episode, stage)
    )""",
    """CREATE TABLE plans (
        id         INTEGER PRIMARY KEY,
        episode    INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        stage      TEXT NOT NULL,
        planner    TEXT NOT NULL,
        value      REAL,
        seconds    REAL,
        iterations INTEGER
    )""",
    "CREATE INDEX plans_by_episode ON plans (episode)",
    """CREATE TABLE states (
        episode INTEGER NOT NULL REFERENCES episodes (id) ON DELETE CASCADE,
        name    TEXT NOT NULL,
        data    BLOB NOT NULL,
        PRIMARY KEY (episode, name)
    )""",
)
_TABLES = {"meta", "episodes", "observations", "plans", "states"}
_EPISODE_COLUMNS = (
    "id, episode_index, task_name, task_hash, seed, status, reason, total_reward, started, ended"
)


@dataclass(frozen=True)
class EpisodeRow:
    """One episode; ``started`` and ``ended`` are UNIX times (s), ``ended`` None while running."""

    id: int
    index: int
    task_name: str | None
    task_hash: str | None
    seed: int
    status: str
    reason: str | None
    total_reward: float | None
    started: float
    ended: float | None


@dataclass(frozen=True)
class Observation:
    """What was observed at one stage: ``state`` (D,), ``action`` (A,) or None, ``reward``."""

    stage: str
    state: np.ndarray
    action: np.ndarray | None
    reward: float | None


@dataclass(frozen=True)
class PlanRow:
    """One planner call: predicted J (``value``), wall-clock ``seconds``, ``iterations``."""

    stage: str
    planner: str
    value: float
    seconds: float
    iterations: int


@dataclass
class _Buffer:
    """What an episode recorded so far; written by ``finish_episode``."""

    # stage -> (state_dim, state bytes, action_dim, action bytes, reward)
    observations: dict[str, tuple] = field(default_factory=dict)
    # (stage, planner, value, seconds, iterations)
    plans: list[tuple] = field(default_factory=list)
    # name -> npz bytes of a component's state after the episode (e.g. a planner's)
    states: dict[str, bytes] = field(default_factory=dict)


def _encode(name: str, value: Any) -> tuple[int, bytes]:
    """A 1-D vector as (dimension, little-endian float64 bytes)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a vector of real numbers, got {value!r}") from error
    if array.ndim != 1:
        raise ValueError(f"{name} must be a 1-D vector, got an array of shape {array.shape}")
    return array.shape[0], array.astype(_VECTOR_DTYPE, copy=False).tobytes()


def _decode(dim: int | None, blob: bytes | None, where: str) -> np.ndarray | None:
    if blob is None:
        return None
    if dim is None or len(blob) != 8 * dim:
        raise DatabaseError(
            f"{where}: the stored vector has {len(blob)} bytes but dimension {dim}; "
            "the database is damaged"
        )
    return np.frombuffer(blob, dtype=_VECTOR_DTYPE).astype(np.float64)


def _real(value: Any, name: str) -> float | None:
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a real number or None, got {value!r}") from error


def _integer(value: Any, name: str) -> int:
    try:
        number = int(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an integer, got {value!r}") from error
    if number != value or not _INT64[0] <= number <= _INT64[1]:
        raise ValueError(f"{name} must be an integer in the signed 64-bit range, got {value!r}")
    return number


def _json_number(value: float | None) -> float | None:
    # Strict JSON has no NaN or infinity; they are exported as null.
    return value if value is not None and math.isfinite(value) else None


def _json_vector(vector: np.ndarray | None) -> list | None:
    if vector is None:
        return None
    return [_json_number(float(x)) for x in vector]


class Database:
    """The episode store on one SQLite file.

    ``Database(path, task_name, task_hash)`` creates the file when it is missing and records
    the task; opening a file created for another task hash raises :class:`DatabaseError`
    unless ``reuse=True``. ``readonly=True`` never writes. ``timeout`` (seconds) is how long a
    statement waits for another process's lock before failing.
    """

    def __init__(
        self,
        path,
        task_name: str | None = None,
        task_hash: str | None = None,
        reuse: bool = False,
        readonly: bool = False,
        timeout: float = 30.0,
    ):
        self.path = Path(path)
        self.readonly = readonly
        self.timeout = float(timeout)
        self._buffers: dict[int, _Buffer] = {}
        self._connection: sqlite3.Connection | None = None
        self._connection = self._connect()
        try:
            self._prepare(task_name, task_hash, reuse)
        except BaseException:
            self._connection.close()
            self._connection = None
            raise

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
        uri = f"{path.resolve().as_uri()}?mode={mode}"
        with self._translated("opening it"):
            return sqlite3.connect(uri, uri=True, timeout=self.timeout, isolation_level=None)

    def _prepare(self, task_name: str | None, task_hash: str | None, reuse: bool) -> None:
        with self._translated("opening it"):
            tables = self._tables()
            if not tables:
                if self.readonly:
                    raise DatabaseError(
                        f"{self.path} is an empty SQLite database, not a tddp database; "
                        "open it without readonly=True to create the tables."
                    )
                self._create_schema(task_name, task_hash)
                tables = self._tables()
            if "meta" not in tables:
                raise DatabaseError(
                    f"{self.path} is an SQLite database but not a tddp database (it has tables "
                    f"{sorted(tables)} and no 'meta' table); it was left untouched. "
                    "Pass another path."
                )
            meta = dict(self._connection.execute("SELECT key, value FROM meta"))
            self._check_version(meta.get("schema_version"))
            if missing := _TABLES - tables:
                raise DatabaseError(
                    f"{self.path} lacks the tables {sorted(missing)} of schema version "
                    f"{SCHEMA_VERSION}; the database is damaged."
                )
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
                mode = self._connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":
                    warnings.warn(
                        f"{self.path}: SQLite could not switch to WAL mode (it is in {mode!r} "
                        "mode); readers will wait for writers.",
                        stacklevel=3,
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
            for statement in _SCHEMA:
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
            connection.execute("BEGIN IMMEDIATE")
        try:
            yield connection
            with self._translated(action):
                connection.execute("COMMIT")
        except BaseException:
            if connection.in_transaction:
                connection.execute("ROLLBACK")
            raise

    # -- writing ---------------------------------------------------------------------------

    def begin_episode(self, index: int, seed: int) -> int:
        """Insert (and commit) a ``running`` row for episode ``index``; return its id.

        A ``running`` row with the same index, left by a run that was killed, is deleted
        with its observations and plans first, so the episode is redone from scratch.
        """
        index, seed = _integer(index, "index"), _integer(seed, "seed")
        connection = self._writable(f"begin episode {index}")
        with self._transaction(f"beginning episode {index}"), self._translated("writing"):
            row = connection.execute(
                "SELECT id, status FROM episodes WHERE episode_index = ?", (index,)
            ).fetchone()
            if row is not None:
                old_id, status = row
                if status != "running":
                    raise DatabaseError(
                        f"episode {index} is already {status} in {self.path}; skip the indices "
                        "in done_indices() when resuming."
                    )
                self._delete_episode(old_id)
            cursor = connection.execute(
                "INSERT INTO episodes (episode_index, task_name, task_hash, seed, status, started)"
                " VALUES (?, ?, ?, ?, 'running', ?)",
                (index, self.task_name, self.task_hash, seed, time.time()),
            )
            episode = cursor.lastrowid
        self._buffers[episode] = _Buffer()
        return episode

    def _delete_episode(self, episode: int) -> None:
        for table in ("observations", "plans", "states"):
            self._db.execute(f"DELETE FROM {table} WHERE episode = ?", (episode,))
        self._db.execute("DELETE FROM episodes WHERE id = ?", (episode,))
        self._buffers.pop(episode, None)

    def _buffer(self, episode: int, action: str) -> _Buffer:
        self._writable(action)
        try:
            return self._buffers[episode]
        except KeyError:
            raise DatabaseError(
                f"cannot {action}: episode id {episode} is not running in this Database "
                "(call begin_episode first; it may already be finished)"
            ) from None

    def record_observation(self, episode: int, stage: str, state, action=None, reward=None) -> None:
        """Buffer what was observed at ``stage``: state (D,), action (A,) or None, reward."""
        buffer = self._buffer(episode, f"record stage {stage!r}")
        if stage in buffer.observations:
            raise DatabaseError(
                f"stage {stage!r} of episode id {episode} was already recorded; each stage is "
                "observed once per episode"
            )
        state_dim, state_blob = _encode(f"the state of stage {stage!r}", state)
        action_dim, action_blob = (None, None)
        if action is not None:
            action_dim, action_blob = _encode(f"the action of stage {stage!r}", action)
        buffer.observations[stage] = (
            state_dim,
            state_blob,
            action_dim,
            action_blob,
            _real(reward, f"the reward of stage {stage!r}"),
        )

    def record_plan(
        self,
        episode: int,
        stage: str,
        planner: str,
        value: float,
        seconds: float,
        iterations: int,
    ) -> None:
        """Buffer one planner call at ``stage``: predicted J, wall-clock seconds, iterations."""
        buffer = self._buffer(episode, f"record a plan at stage {stage!r}")
        buffer.plans.append(
            (
                stage,
                str(planner),
                _real(value, "the plan's value"),
                _real(seconds, "the plan's seconds"),
                _integer(iterations, "the plan's iterations"),
            )
        )

    def record_state(self, episode: int, name: str, arrays: dict[str, np.ndarray]) -> None:
        """Buffer the state of a component (arrays by key) as it is after this episode.

        Written with the episode by :meth:`finish_episode`; :meth:`latest_state` returns the
        one of the last finished episode, so a resumed run continues exactly where the
        uninterrupted one would be (planners keep reference states across episodes).
        """
        buffer = self._buffer(episode, f"record the state {name!r}")
        stream = io.BytesIO()
        np.savez(stream, **{key: np.asarray(value) for key, value in arrays.items()})
        buffer.states[str(name)] = stream.getvalue()

    def latest_state(self, name: str) -> dict[str, np.ndarray] | None:
        """The state ``name`` recorded with the finished episode of the highest index."""
        rows = self._query(
            "SELECT s.data FROM states s JOIN episodes e ON e.id = s.episode "
            "WHERE s.name = ? AND e.status IN ('done', 'failed') "
            "ORDER BY e.episode_index DESC LIMIT 1",
            (str(name),),
        )
        if not rows:
            return None
        with np.load(io.BytesIO(rows[0][0]), allow_pickle=False) as data:
            return {key: data[key] for key in data.files}

    def finish_episode(
        self,
        episode: int,
        status: str = "done",
        reason: str | None = None,
        total_reward: float | None = None,
    ) -> None:
        """Write the buffered observations and plans and the final status in ONE transaction."""
        if status not in FINISHED:
            raise ValueError(f"status must be 'done' or 'failed', got {status!r}")
        total_reward = _real(total_reward, "total_reward")
        self._writable(f"finish episode id {episode}")
        buffer = self._buffers.get(episode, _Buffer())
        action = f"finishing episode id {episode}"
        with self._transaction(action) as connection, self._translated(action):
            row = connection.execute(
                "SELECT status FROM episodes WHERE id = ?", (episode,)
            ).fetchone()
            if row is None or row[0] != "running":
                raise DatabaseError(
                    f"cannot finish episode id {episode} in {self.path}: it is "
                    + ("not there (a later begin_episode redid it)" if row is None else row[0])
                )
            self._insert_observations(connection, episode, buffer)
            self._insert_plans(connection, episode, buffer)
            connection.executemany(
                "INSERT INTO states (episode, name, data) VALUES (?, ?, ?)",
                [(episode, name, data) for name, data in buffer.states.items()],
            )
            connection.execute(
                "UPDATE episodes SET status = ?, reason = ?, total_reward = ?, ended = ? "
                "WHERE id = ?",
                (status, reason, total_reward, time.time(), episode),
            )
        self._buffers.pop(episode, None)

    def _insert_observations(self, connection, episode: int, buffer: _Buffer) -> None:
        connection.executemany(
            "INSERT INTO observations "
            "(episode, stage, state_dim, state, action_dim, action, reward) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            [(episode, stage, *record) for stage, record in buffer.observations.items()],
        )

    def _insert_plans(self, connection, episode: int, buffer: _Buffer) -> None:
        connection.executemany(
            "INSERT INTO plans (episode, stage, planner, value, seconds, iterations) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            [(episode, *plan) for plan in buffer.plans],
        )

    # -- reading ---------------------------------------------------------------------------

    def _query(self, sql: str, parameters: Sequence = ()) -> list[tuple]:
        with self._translated("reading"):
            return self._db.execute(sql, parameters).fetchall()

    def episodes(self, status: str | None = None) -> list[EpisodeRow]:
        """Every episode (or those with ``status``), ordered by index."""
        if status is None:
            rows = self._query(f"SELECT {_EPISODE_COLUMNS} FROM episodes ORDER BY episode_index")
        else:
            if status not in STATUSES:
                raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
            rows = self._query(
                f"SELECT {_EPISODE_COLUMNS} FROM episodes WHERE status = ? ORDER BY episode_index",
                (status,),
            )
        return [EpisodeRow(*row) for row in rows]

    def episode(self, episode: int) -> EpisodeRow:
        """The episode with id ``episode``."""
        rows = self._query(f"SELECT {_EPISODE_COLUMNS} FROM episodes WHERE id = ?", (episode,))
        if not rows:
            raise DatabaseError(f"there is no episode id {episode} in {self.path}")
        return EpisodeRow(*rows[0])

    def done_indices(self) -> set[int]:
        """Indices of the finished episodes (done or failed): a resumed run skips them."""
        rows = self._query("SELECT episode_index FROM episodes WHERE status IN ('done', 'failed')")
        return {index for (index,) in rows}

    def best_episodes(self, k: int, min_reward: float | None = None) -> list[EpisodeRow]:
        """The ``k`` done episodes of highest total reward (ties: lower index first)."""
        if k <= 0:
            return []
        where = "status = 'done' AND total_reward IS NOT NULL"
        parameters: list = []
        if min_reward is not None:
            where += " AND total_reward >= ?"
            parameters.append(float(min_reward))
        rows = self._query(
            f"SELECT {_EPISODE_COLUMNS} FROM episodes WHERE {where} "
            "ORDER BY total_reward DESC, episode_index ASC LIMIT ?",
            (*parameters, int(k)),
        )
        return [EpisodeRow(*row) for row in rows]

    def observations(self, episode: int) -> dict[str, Observation]:
        """Stage name -> what was observed there, in the order the stages were recorded."""
        rows = self._query(
            "SELECT stage, state_dim, state, action_dim, action, reward FROM observations "
            "WHERE episode = ? ORDER BY id",
            (episode,),
        )
        return {
            stage: Observation(
                stage,
                _decode(state_dim, state, f"episode id {episode}, stage {stage!r}"),
                _decode(action_dim, action, f"episode id {episode}, stage {stage!r}"),
                reward,
            )
            for stage, state_dim, state, action_dim, action, reward in rows
        }

    def plans(self, episode: int) -> list[PlanRow]:
        """The planner calls of an episode, in the order they were recorded."""
        rows = self._query(
            "SELECT stage, planner, value, seconds, iterations FROM plans "
            "WHERE episode = ? ORDER BY id",
            (episode,),
        )
        return [
            PlanRow(stage, planner, math.nan if value is None else value, seconds, iterations)
            for stage, planner, value, seconds, iterations in rows
        ]

    def actions_from(self, episode: int, stages: list[str]) -> dict[str, np.ndarray]:
        """The actions the episode took at ``stages`` (in that order), skipping action-less ones."""
        recorded = self.observations(episode)
        return {
            stage: recorded[stage].action
            for stage in stages
            if stage in recorded and recorded[stage].action is not None
        }

    def samples(
        self, inputs: list[str], output: str, action_stages: list[str] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The (inputs, outputs) samples of one process over the finished episodes.

        Returns X (M, D_in): the states of ``inputs`` in order, then the actions of those
        input stages listed in ``action_stages`` (in input order); and Y (M, D_out): the
        state of ``output``. One row per finished episode (done or failed), in index order,
        that observed every input and the output (and the listed actions). No sample gives
        arrays of shape (0, 0).
        """
        action_set = set(action_stages or ())
        acting = [stage for stage in inputs if stage in action_set]
        wanted = list(dict.fromkeys([*inputs, output]))
        marks = ", ".join("?" * len(wanted))
        rows = self._query(
            "SELECT e.episode_index, o.stage, o.state_dim, o.state, o.action_dim, o.action "
            "FROM observations AS o JOIN episodes AS e ON e.id = o.episode "
            f"WHERE e.status IN ('done', 'failed') AND o.stage IN ({marks}) "
            "ORDER BY e.episode_index",
            wanted,
        )
        by_episode: dict[int, dict[str, tuple]] = {}
        for index, stage, *vectors in rows:
            by_episode.setdefault(index, {})[stage] = vectors
        complete = [
            (index, seen)
            for index, seen in by_episode.items()
            if all(stage in seen for stage in wanted)
            and all(seen[stage][3] is not None for stage in acting)
        ]
        if not complete:
            return np.zeros((0, 0)), np.zeros((0, 0))
        states = {stage: self._column(complete, stage, 0) for stage in inputs}
        actions = {stage: self._column(complete, stage, 2) for stage in acting}
        state_slices, action_slices = layout.slices(
            inputs,
            {stage: v.shape[1] for stage, v in states.items()},
            {stage: v.shape[1] for stage, v in actions.items()},
        )
        x = layout.assemble(state_slices, action_slices, states, actions, batch=len(complete))
        y = self._column(complete, output, 0)
        return x, y

    def _column(self, complete: list, stage: str, at: int) -> np.ndarray:
        """The vectors of ``stage`` (at=0: state, at=2: action) of every episode, as (M, D)."""
        dims = {seen[stage][at] for _, seen in complete}
        if len(dims) != 1:
            which = "action" if at else "state"
            found = {seen[stage][at]: index for index, seen in complete}
            raise DatabaseError(
                f"the {which} of stage {stage!r} has different dimensions in different "
                f"episodes of {self.path} (dimension: an episode index having it = {found}); "
                "samples cannot be stacked"
            )
        (dim,) = dims
        blob = b"".join(seen[stage][at + 1] for _, seen in complete)
        return np.frombuffer(blob, dtype=_VECTOR_DTYPE).astype(np.float64).reshape(-1, dim)

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check``: ``"ok"`` or the problems found, one a line."""
        rows = self._query("PRAGMA integrity_check")
        return "\n".join(str(row[0]) for row in rows)

    # -- export ----------------------------------------------------------------------------

    def _records(self) -> Iterator[tuple[EpisodeRow, dict[str, Observation], list[PlanRow]]]:
        with self._translated("reading"):
            self._db.execute("BEGIN")  # one snapshot for the whole export
            try:
                for row in self.episodes():
                    yield row, self.observations(row.id), self.plans(row.id)
            finally:
                self._db.execute("COMMIT")

    def export_csv(self, directory) -> list[Path]:
        """Write episodes.csv, observations.csv and plans.csv into ``directory``.

        Vectors are JSON lists; missing values are empty cells. Returns the three paths.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        names = ("episodes.csv", "observations.csv", "plans.csv")
        headers = (
            ["id", "index", "task_name", "task_hash", "seed", "status", "reason",
             "total_reward", "started", "ended"],
            ["episode", "index", "stage", "state", "action", "reward"],
            ["episode", "index", "stage", "planner", "value", "seconds", "iterations"],
        )  # fmt: skip
        temporaries = [directory / f".{name}.{os.getpid()}.tmp" for name in names]
        files = [open(path, "w", newline="", encoding="utf-8") for path in temporaries]
        try:
            writers = [csv.writer(file) for file in files]
            for writer, header in zip(writers, headers, strict=True):
                writer.writerow(header)
            for row, observations, plans in self._records():
                writers[0].writerow(
                    ["" if value is None else value for value in asdict(row).values()]
                )
                for seen in observations.values():
                    writers[1].writerow(
                        [row.id, row.index, seen.stage, json.dumps(_json_vector(seen.state)),
                         "" if seen.action is None else json.dumps(_json_vector(seen.action)),
                         "" if seen.reward is None else seen.reward]
                    )  # fmt: skip
                for plan in plans:
                    writers[2].writerow(
                        [row.id, row.index, plan.stage, plan.planner, plan.value, plan.seconds,
                         plan.iterations]
                    )  # fmt: skip
        except BaseException:
            for file, path in zip(files, temporaries, strict=True):
                file.close()
                path.unlink(missing_ok=True)
            raise
        paths = [directory / name for name in names]
        for file, temporary, path in zip(files, temporaries, paths, strict=True):
            file.close()
            os.replace(temporary, path)
        return paths

    def export_json(self, path) -> Path:
        """Write every episode, with its observations and plans, as one JSON document.

        Non-finite numbers (NaN, infinities) are written as null, to keep the file strict JSON.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        episodes = []
        for row, observations, plans in self._records():
            record = asdict(row)
            record["total_reward"] = _json_number(row.total_reward)
            record["observations"] = [
                {
                    "stage": seen.stage,
                    "state": _json_vector(seen.state),
                    "action": _json_vector(seen.action),
                    "reward": _json_number(seen.reward),
                }
                for seen in observations.values()
            ]
            record["plans"] = [
                {**asdict(plan), "value": _json_number(plan.value),
                 "seconds": _json_number(plan.seconds)}
                for plan in plans
            ]  # fmt: skip
            episodes.append(record)
        document = {
            "schema_version": SCHEMA_VERSION,
            "task_name": self.created_task_name,
            "task_hash": self.created_task_hash,
            "episodes": episodes,
        }
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            with open(temporary, "w", encoding="utf-8") as file:
                json.dump(document, file, indent=1, allow_nan=False)
            os.replace(temporary, path)
        finally:
            temporary.unlink(missing_ok=True)
        return path

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Close the file. Episodes begun and not finished stay ``running`` (redone on resume)."""
        if self._connection is not None:
            self._connection.close()
            self._connection = None
            self._buffers.clear()

    def __enter__(self) -> Database:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._connection is None else ("read-only" if self.readonly else "open")
        task_name = getattr(self, "task_name", None)
        return f"Database({str(self.path)!r}, task_name={task_name!r}, {state})"
