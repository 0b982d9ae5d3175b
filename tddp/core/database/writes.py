"""Writing episodes: the ``running`` row, the buffered records, the one final transaction.

What an episode records (observations, plans, branches, component states) is buffered in
memory by a [`Recorder`][tddp.core.database.writes.Recorder] and written with the
episode's final status in one transaction by ``finish``; see the package's docstring for
why a killed run loses nothing finished.
"""

from __future__ import annotations

import io
import json
import sqlite3
import time

import numpy as np
from numpy.typing import ArrayLike

from tddp.core.database.connection import Connection
from tddp.core.database.records import Buffer, encode, integer, real
from tddp.core.database.schema import FINISHED
from tddp.core.errors import DatabaseError


class Recorder:
    """The episodes being recorded through one connection, each with its buffer.

    ``task_name`` and ``task_hash`` are written into each episode's row.
    """

    def __init__(self, connection: Connection, task_name: str | None, task_hash: str | None):
        self.connection = connection
        self.task_name, self.task_hash = task_name, task_hash
        self.buffers: dict[int, Buffer] = {}

    def begin(self, index: int, seed: int) -> int:
        """Commit a ``running`` row for episode ``index`` (redoing a killed one); its id."""
        index, seed = integer(index, "index"), integer(seed, "seed")
        self.connection.writable(f"begin episode {index}")
        with self.connection.transaction(f"beginning episode {index}") as sql:
            row = sql.execute(
                "SELECT id, status FROM episodes WHERE episode_index = ?", (index,)
            ).fetchone()
            if row is not None:
                old_id, status = row
                if status != "running":
                    raise DatabaseError(
                        f"episode {index} is already {status} in {self.connection.path}; skip "
                        "the indices in done_indices() when resuming."
                    )
                for table in ("observations", "plans", "branches", "states"):
                    sql.execute(f"DELETE FROM {table} WHERE episode = ?", (old_id,))
                sql.execute("DELETE FROM episodes WHERE id = ?", (old_id,))
                self.buffers.pop(old_id, None)
            cursor = sql.execute(
                "INSERT INTO episodes (episode_index, task_name, task_hash, seed, status, started)"
                " VALUES (?, ?, ?, ?, 'running', ?)",
                (index, self.task_name, self.task_hash, seed, time.time()),
            )
            episode = cursor.lastrowid
        self.buffers[episode] = Buffer()
        return episode

    def buffer(self, episode: int, action: str) -> Buffer:
        """The buffer of a running episode, or a DatabaseError naming ``action``."""
        self.connection.writable(action)
        try:
            return self.buffers[episode]
        except KeyError:
            raise DatabaseError(
                f"cannot {action}: episode id {episode} is not running in this Database "
                "(call begin_episode first; it may already be finished)"
            ) from None

    def observe(self, episode: int, stage: str, state, action, reward) -> None:
        buffer = self.buffer(episode, f"record stage {stage!r}")
        if stage in buffer.observations:
            raise DatabaseError(
                f"stage {stage!r} of episode id {episode} was already recorded; each stage is "
                "observed once per episode"
            )
        state_dim, state_blob = encode(f"the state of stage {stage!r}", state)
        action_dim, action_blob = (None, None)
        if action is not None:
            action_dim, action_blob = encode(f"the action of stage {stage!r}", action)
        reward = real(reward, f"the reward of stage {stage!r}")
        buffer.observations[stage] = (state_dim, state_blob, action_dim, action_blob, reward)

    def plan(self, episode: int, stage: str, planner, value, seconds, iterations) -> None:
        buffer = self.buffer(episode, f"record a plan at stage {stage!r}")
        buffer.plans.append(
            (
                stage,
                str(planner),
                real(value, "the plan's value"),
                real(seconds, "the plan's seconds"),
                integer(iterations, "the plan's iterations"),
            )
        )

    def state(self, episode: int, name: str, arrays: dict[str, ArrayLike]) -> None:
        buffer = self.buffer(episode, f"record the state {name!r}")
        stream = io.BytesIO()
        np.savez(stream, **{key: np.asarray(value) for key, value in arrays.items()})
        buffer.states[str(name)] = stream.getvalue()

    def branch(self, episode: int, stage: str, kind: str, taken: list[str]) -> None:
        if kind not in ("selection", "bifurcation"):
            raise ValueError(f"kind must be 'selection' or 'bifurcation', got {kind!r}")
        names = json.dumps([str(name) for name in taken])
        self.buffer(episode, f"record the branch at stage {stage!r}").branches[str(stage)] = (
            kind,
            names,
        )

    def finish(self, episode: int, status: str, reason, total_reward) -> None:
        """Write the buffer and the final status in one transaction (kept on failure)."""
        if status not in FINISHED:
            raise ValueError(f"status must be 'done' or 'failed', got {status!r}")
        total_reward = real(total_reward, "total_reward")
        self.connection.writable(f"finish episode id {episode}")
        buffer = self.buffers.get(episode, Buffer())
        with self.connection.transaction(f"finishing episode id {episode}") as sql:
            row = sql.execute("SELECT status FROM episodes WHERE id = ?", (episode,)).fetchone()
            if row is None or row[0] != "running":
                raise DatabaseError(
                    f"cannot finish episode id {episode} in {self.connection.path}: it is "
                    + ("not there (a later begin_episode redid it)" if row is None else row[0])
                )
            insert_observations(sql, episode, buffer)
            insert_plans(sql, episode, buffer)
            sql.executemany(
                "INSERT INTO branches (episode, stage, kind, taken) VALUES (?, ?, ?, ?)",
                [(episode, stage, *row) for stage, row in buffer.branches.items()],
            )
            sql.executemany(
                "INSERT INTO states (episode, name, data) VALUES (?, ?, ?)",
                [(episode, name, data) for name, data in buffer.states.items()],
            )
            sql.execute(
                "UPDATE episodes SET status = ?, reason = ?, total_reward = ?, ended = ? "
                "WHERE id = ?",
                (status, reason, total_reward, time.time(), episode),
            )
        self.buffers.pop(episode, None)


def insert_observations(sql: sqlite3.Connection, episode: int, buffer: Buffer) -> None:
    """The buffered observations of ``episode``, inside the finishing transaction."""
    sql.executemany(
        "INSERT INTO observations "
        "(episode, stage, state_dim, state, action_dim, action, reward) "
        "VALUES (?, ?, ?, ?, ?, ?, ?)",
        [(episode, stage, *record) for stage, record in buffer.observations.items()],
    )


def insert_plans(sql: sqlite3.Connection, episode: int, buffer: Buffer) -> None:
    """The buffered plans of ``episode``, inside the finishing transaction."""
    sql.executemany(
        "INSERT INTO plans (episode, stage, planner, value, seconds, iterations) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        [(episode, *plan) for plan in buffer.plans],
    )
