"""Reading episodes back: the episodes table, each episode's observations and plans, its
branches and the component states, each value type-checked as it is read."""

from __future__ import annotations

import io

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
    taken_branches,
)
from tddp.core.database.schema import EPISODE_COLUMNS, STATUSES
from tddp.core.errors import DatabaseError


def episodes(connection: Connection, status: str | None = None) -> list[EpisodeRow]:
    """Every episode (or those with ``status``), ordered by index."""
    if status is None:
        rows = connection.query(f"SELECT {EPISODE_COLUMNS} FROM episodes ORDER BY episode_index")
    else:
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        rows = connection.query(
            f"SELECT {EPISODE_COLUMNS} FROM episodes WHERE status = ? ORDER BY episode_index",
            (status,),
        )
    return [episode_row(row, connection.path) for row in rows]


def episode(connection: Connection, episode_id: int) -> EpisodeRow:
    """The episode with id ``episode_id``."""
    rows = connection.query(f"SELECT {EPISODE_COLUMNS} FROM episodes WHERE id = ?", (episode_id,))
    if not rows:
        raise DatabaseError(f"there is no episode id {episode_id} in {connection.path}")
    return episode_row(rows[0], connection.path)


def done_indices(connection: Connection) -> set[int]:
    """Indices of the finished episodes (done or failed)."""
    rows = connection.query("SELECT episode_index FROM episodes WHERE status IN ('done', 'failed')")
    if any(isinstance(i, bool) or not isinstance(i, int) for (i,) in rows):
        raise damaged(str(connection.path), "an episode index is not an integer")
    return {index for (index,) in rows}


def best_episodes(
    connection: Connection, k: int, min_reward: float | None = None
) -> list[EpisodeRow]:
    """The ``k`` done episodes of highest total reward (ties: lower index first)."""
    if k <= 0:
        return []
    where = "status = 'done' AND total_reward IS NOT NULL"
    parameters: list = []
    if min_reward is not None:
        where += " AND total_reward >= ?"
        parameters.append(float(min_reward))
    rows = connection.query(
        f"SELECT {EPISODE_COLUMNS} FROM episodes WHERE {where} "
        "ORDER BY total_reward DESC, episode_index ASC LIMIT ?",
        (*parameters, int(k)),
    )
    return [episode_row(row, connection.path) for row in rows]


def observations(connection: Connection, episode_id: int) -> dict[str, Observation]:
    """Stage name -> what was observed there, in the order the stages were recorded."""
    rows = connection.query(
        "SELECT stage, state_dim, state, action_dim, action, reward FROM observations "
        "WHERE episode = ? ORDER BY id",
        (episode_id,),
    )
    where = f"{connection.path}, episode id {episode_id}"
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


def plans(connection: Connection, episode_id: int) -> list[PlanRow]:
    """The planner calls of an episode, in the order they were recorded."""
    rows = connection.query(
        "SELECT stage, planner, value, seconds, iterations FROM plans "
        "WHERE episode = ? ORDER BY id",
        (episode_id,),
    )
    return [plan_row(row, f"{connection.path}, episode id {episode_id}") for row in rows]


def branches(connection: Connection, episode_id: int) -> dict[str, tuple[str, list[str]]]:
    """``{stage: (kind, successors taken)}`` of one episode, in stage-name order."""
    rows = connection.query(
        "SELECT stage, kind, taken FROM branches WHERE episode = ? ORDER BY stage",
        (episode_id,),
    )
    where = f"{connection.path}, episode id {episode_id}"
    return {
        stage: (kind, taken_branches(f"{where}, stage {stage!r}", taken))
        for stage, kind, taken in rows
    }


def latest_state(connection: Connection, name: str) -> dict[str, np.ndarray] | None:
    """The state ``name`` recorded with the finished episode of the highest index."""
    rows = connection.query(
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
            f"{connection.path}, the state {name!r}",
            f"it is not a readable array file ({error})",
        ) from None


def integrity_check(connection: Connection) -> str:
    """SQLite's ``PRAGMA integrity_check``: ``"ok"`` or the problems found, one a line."""
    return "\n".join(str(row[0]) for row in connection.query("PRAGMA integrity_check"))
