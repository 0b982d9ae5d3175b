"""Writing an episode: its ``running`` row, the buffered records, the one final transaction.

What an episode records (observations, plans, branches, component states) is buffered
in memory and written with the episode's final status in one transaction by
`finish_episode`; see the package's docstring for why a killed run loses nothing
finished.
"""

from __future__ import annotations

import time

from numpy.typing import ArrayLike

from tddp.core.database.connection import Connection
from tddp.core.database.records import Buffer, encode, integer, real
from tddp.core.database.schema import FINISHED
from tddp.core.errors import DatabaseError


class EpisodeWrites(Connection):
    """The writes of [`tddp.Database`][tddp.Database]: episodes, observations and plans."""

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
