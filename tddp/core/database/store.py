"""The episode store: buffered, all-or-nothing episode writes and the queries on them."""

from __future__ import annotations

import io
import json
import sqlite3
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from tddp.core.database import export
from tddp.core.database.connection import Connection
from tddp.core.database.records import (
    Buffer,
    EpisodeRow,
    Observation,
    PlanRow,
    damaged,
    decode,
    encode,
    episode_row,
    integer,
    plan_row,
    real,
    reward_of,
)
from tddp.core.database.samples import bifurcation_samples, process_samples, taken_branches
from tddp.core.database.schema import EPISODE_COLUMNS, FINISHED, STATUSES
from tddp.core.errors import DatabaseError


class Database(Connection):
    """The episode store on one SQLite file.

    ``Database(path, task_name, task_hash)`` creates the file when it is missing and records
    the task; opening a file created for another task hash raises
    [`DatabaseError`][tddp.DatabaseError] unless ``reuse=True``. ``readonly=True`` never
    writes. ``timeout`` (seconds) is how long a statement waits for another process's lock
    before failing.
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
        self._buffers: dict[int, Buffer] = {}
        self._connection: sqlite3.Connection | None = None
        self._connection = self._connect()
        try:
            self._prepare(task_name, task_hash, reuse)
        except BaseException:
            self._connection.close()
            self._connection = None
            raise

    # -- writing ---------------------------------------------------------------------------

    def begin_episode(self, index: int, seed: int) -> int:
        """Insert (and commit) a ``running`` row for episode ``index``; return its id.

        A ``running`` row with the same index, left by a run that was killed, is deleted
        with its observations and plans first, so the episode is redone from scratch.
        """
        index, seed = integer(index, "index"), integer(seed, "seed")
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
        self._buffers[episode] = Buffer()
        return episode

    def _delete_episode(self, episode: int) -> None:
        for table in ("observations", "plans", "states"):
            self._db.execute(f"DELETE FROM {table} WHERE episode = ?", (episode,))
        self._db.execute("DELETE FROM episodes WHERE id = ?", (episode,))
        self._buffers.pop(episode, None)

    def _buffer(self, episode: int, action: str) -> Buffer:
        self._writable(action)
        try:
            return self._buffers[episode]
        except KeyError:
            raise DatabaseError(
                f"cannot {action}: episode id {episode} is not running in this Database "
                "(call begin_episode first; it may already be finished)"
            ) from None

    def record_observation(
        self,
        episode: int,
        stage: str,
        state: ArrayLike,
        action: ArrayLike | None = None,
        reward: float | None = None,
    ) -> None:
        """Buffer what was observed at ``stage``; written by `finish_episode`.

        Args:
            episode: the episode id from `begin_episode`.
            stage: the stage observed.
            state: its state (D,).
            action: the action taken there (A,), or ``None``.
            reward: the reward of its state, or ``None``.
        """
        buffer = self._buffer(episode, f"record stage {stage!r}")
        if stage in buffer.observations:
            raise DatabaseError(
                f"stage {stage!r} of episode id {episode} was already recorded; each stage is "
                "observed once per episode"
            )
        state_dim, state_blob = encode(f"the state of stage {stage!r}", state)
        action_dim, action_blob = (None, None)
        if action is not None:
            action_dim, action_blob = encode(f"the action of stage {stage!r}", action)
        buffer.observations[stage] = (
            state_dim,
            state_blob,
            action_dim,
            action_blob,
            real(reward, f"the reward of stage {stage!r}"),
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
        """Buffer one planner call; written by `finish_episode`.

        Args:
            episode: the episode id from `begin_episode`.
            stage: the stage planned from.
            planner: the planner plugin's name.
            value: the predicted J (NaN for a random plan).
            seconds: the wall-clock time of the plan.
            iterations: the planner's iterations.
        """
        buffer = self._buffer(episode, f"record a plan at stage {stage!r}")
        buffer.plans.append(
            (
                stage,
                str(planner),
                real(value, "the plan's value"),
                real(seconds, "the plan's seconds"),
                integer(iterations, "the plan's iterations"),
            )
        )

    def record_state(self, episode: int, name: str, arrays: dict[str, np.ndarray]) -> None:
        """Buffer the state of a component as it is after this episode.

        Written with the episode by `finish_episode`; `latest_state` returns the
        one of the last finished episode, so a resumed run continues exactly where the
        uninterrupted one would be (planners keep reference states across episodes).

        Args:
            episode: the episode id from `begin_episode`.
            name: the component, e.g. ``"planner"``.
            arrays: its state, ``{key: array}``.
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
        try:
            with np.load(io.BytesIO(rows[0][0]), allow_pickle=False) as data:
                return {key: data[key] for key in data.files}
        except Exception as error:  # np.load raises many kinds for a garbage blob
            raise damaged(
                f"{self.path}, the state {name!r}", f"it is not a readable array file ({error})"
            ) from None

    def record_branch(self, episode: int, stage: str, kind: str, taken: list[str]) -> None:
        """Buffer which successors of ``stage`` the episode took.

        Args:
            episode: the episode id from `begin_episode`.
            stage: a selecting or bifurcating stage.
            kind: ``"selection"`` (the skill chosen) or ``"bifurcation"`` (the branches
                that happened; possibly none, possibly several).
            taken: the successor stages taken.
        """
        if kind not in ("selection", "bifurcation"):
            raise ValueError(f"kind must be 'selection' or 'bifurcation', got {kind!r}")
        names = [str(name) for name in taken]
        self._buffer(episode, f"record the branch at stage {stage!r}").branches[str(stage)] = (
            kind,
            json.dumps(names),
        )

    def branches(self, episode: int) -> dict[str, tuple[str, list[str]]]:
        """``{stage: (kind, successors taken)}`` of one episode, in stage-name order."""
        rows = self._query(
            "SELECT stage, kind, taken FROM branches WHERE episode = ? ORDER BY stage", (episode,)
        )
        where = f"{self.path}, episode id {episode}"
        return {
            stage: (kind, taken_branches(f"{where}, stage {stage!r}", taken))
            for stage, kind, taken in rows
        }

    def bifurcation_samples(
        self, stage: str, branches: list[str], acting: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """The samples of a bifurcation model: X (M, D [+ A]) the stage's state (then its
        action when ``acting``), Y (M, len(branches)) 1 where the branch was taken, else 0.

        One row per finished episode, in index order, that recorded the stage's outcome.
        """
        return bifurcation_samples(self, stage, branches, acting)

    def finish_episode(
        self,
        episode: int,
        status: str = "done",
        reason: str | None = None,
        total_reward: float | None = None,
    ) -> None:
        """Write the buffered observations and plans and the final status in ONE transaction.

        Args:
            episode: the episode id from `begin_episode`.
            status: ``"done"`` or ``"failed"``.
            reason: why a failed episode failed.
            total_reward: the episode's total reward (``None`` when it failed).
        """
        if status not in FINISHED:
            raise ValueError(f"status must be 'done' or 'failed', got {status!r}")
        total_reward = real(total_reward, "total_reward")
        self._writable(f"finish episode id {episode}")
        buffer = self._buffers.get(episode, Buffer())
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
                "INSERT INTO branches (episode, stage, kind, taken) VALUES (?, ?, ?, ?)",
                [(episode, stage, *row) for stage, row in buffer.branches.items()],
            )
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

    def _insert_observations(self, connection, episode: int, buffer: Buffer) -> None:
        connection.executemany(
            "INSERT INTO observations "
            "(episode, stage, state_dim, state, action_dim, action, reward) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            [(episode, stage, *record) for stage, record in buffer.observations.items()],
        )

    def _insert_plans(self, connection, episode: int, buffer: Buffer) -> None:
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
            rows = self._query(f"SELECT {EPISODE_COLUMNS} FROM episodes ORDER BY episode_index")
        else:
            if status not in STATUSES:
                raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
            rows = self._query(
                f"SELECT {EPISODE_COLUMNS} FROM episodes WHERE status = ? ORDER BY episode_index",
                (status,),
            )
        return [episode_row(row, self.path) for row in rows]

    def episode(self, episode: int) -> EpisodeRow:
        """The episode with id ``episode``."""
        rows = self._query(f"SELECT {EPISODE_COLUMNS} FROM episodes WHERE id = ?", (episode,))
        if not rows:
            raise DatabaseError(f"there is no episode id {episode} in {self.path}")
        return episode_row(rows[0], self.path)

    def done_indices(self) -> set[int]:
        """Indices of the finished episodes (done or failed): a resumed run skips them."""
        rows = self._query("SELECT episode_index FROM episodes WHERE status IN ('done', 'failed')")
        if any(isinstance(i, bool) or not isinstance(i, int) for (i,) in rows):
            raise damaged(str(self.path), "an episode index is not an integer")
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
            f"SELECT {EPISODE_COLUMNS} FROM episodes WHERE {where} "
            "ORDER BY total_reward DESC, episode_index ASC LIMIT ?",
            (*parameters, int(k)),
        )
        return [episode_row(row, self.path) for row in rows]

    def observations(self, episode: int) -> dict[str, Observation]:
        """Stage name -> what was observed there, in the order the stages were recorded."""
        rows = self._query(
            "SELECT stage, state_dim, state, action_dim, action, reward FROM observations "
            "WHERE episode = ? ORDER BY id",
            (episode,),
        )
        where = f"{self.path}, episode id {episode}"
        out = {}
        for stage, state_dim, state, action_dim, action, reward in rows:
            at = f"{where}, stage {stage!r}"
            if not isinstance(stage, str):
                raise damaged(at, f"the stage name is {type(stage).__name__}, not text")
            vector = decode(state_dim, state, at)
            if vector is None:
                raise damaged(at, "the state is missing")
            out[stage] = Observation(
                stage, vector, decode(action_dim, action, at), reward_of(reward, at)
            )
        return out

    def plans(self, episode: int) -> list[PlanRow]:
        """The planner calls of an episode, in the order they were recorded."""
        rows = self._query(
            "SELECT stage, planner, value, seconds, iterations FROM plans "
            "WHERE episode = ? ORDER BY id",
            (episode,),
        )
        return [plan_row(row, f"{self.path}, episode id {episode}") for row in rows]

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
        input stages listed in ``action_stages`` (in input order), as
        `tddp.core.layout.assemble` lays a process's input out; and Y (M, D_out): the
        state of ``output``. One row per finished episode (done or failed), in index order,
        that observed every input and the output (and the listed actions). No sample gives
        arrays of shape (0, 0).
        """
        return process_samples(self, inputs, output, action_stages)

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check``: ``"ok"`` or the problems found, one a line."""
        rows = self._query("PRAGMA integrity_check")
        return "\n".join(str(row[0]) for row in rows)

    # -- export ----------------------------------------------------------------------------

    def export_csv(self, directory) -> list[Path]:
        """Write episodes.csv, observations.csv and plans.csv into ``directory``.

        Vectors are JSON lists; missing values are empty cells. Returns the three paths.
        """
        return export.to_csv(self, directory)

    def export_json(self, path) -> Path:
        """Write every episode, with its observations and plans, as one JSON document.

        Non-finite numbers (NaN, infinities) are written as null, to keep the file strict JSON.
        """
        return export.to_json(self, path)
