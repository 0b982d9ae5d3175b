"""Reading episodes back: the episodes table, each episode's observations and plans, and
the samples the learned models train on."""

from __future__ import annotations

import numpy as np

from tddp.core.database.connection import Connection
from tddp.core.database.records import (
    EpisodeRow,
    Observation,
    PlanRow,
    damaged,
    decode,
    episode_row,
    plan_row,
    reward_of,
)
from tddp.core.database.samples import process_samples
from tddp.core.database.schema import EPISODE_COLUMNS, STATUSES
from tddp.core.errors import DatabaseError


class EpisodeReads(Connection):
    """The queries of [`tddp.Database`][tddp.Database] on episodes, observations and plans."""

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
