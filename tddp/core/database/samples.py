"""A process's (inputs, outputs) samples from the finished episodes of a database, and a
bifurcation model's (the stage's state and action, which branches were taken)."""

from __future__ import annotations

import numpy as np

from tddp.core import layout
from tddp.core.database.connection import Connection
from tddp.core.database.records import damaged, decode, taken_branches
from tddp.core.errors import DatabaseError


def process_samples(
    connection: Connection, inputs: list[str], output: str, action_stages: list[str] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """X (M, D_in) and Y (M, D_out) of one process: see ``Database.samples``."""
    action_set = set(action_stages or ())
    acting = [stage for stage in inputs if stage in action_set]
    wanted = list(dict.fromkeys([*inputs, output]))
    marks = ", ".join("?" * len(wanted))
    rows = connection.query(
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
    states = {stage: _column(connection.path, complete, stage, 0) for stage in inputs}
    actions = {stage: _column(connection.path, complete, stage, 2) for stage in acting}
    state_slices, action_slices = layout.slices(
        inputs,
        {stage: v.shape[1] for stage, v in states.items()},
        {stage: v.shape[1] for stage, v in actions.items()},
    )
    x = layout.assemble(state_slices, action_slices, states, actions, batch=len(complete))
    y = _column(connection.path, complete, output, 0)
    return x, y


def _column(path, complete: list, stage: str, at: int) -> np.ndarray:
    """The vectors of ``stage`` (at=0: state, at=2: action) of every episode, as (M, D)."""
    dims = {seen[stage][at] for _, seen in complete}
    if len(dims) != 1:
        which = "action" if at else "state"
        found = {seen[stage][at]: index for index, seen in complete}
        raise DatabaseError(
            f"the {which} of stage {stage!r} has different dimensions in different "
            f"episodes of {path} (dimension: an episode index having it = {found}); "
            "samples cannot be stacked"
        )
    (dim,) = dims
    # Each vector is decoded (and checked) on its own: a damaged one is named, not reshaped.
    vectors = []
    for index, seen in complete:
        where = f"{path}, episode {index}, stage {stage!r}"
        vector = decode(seen[stage][at], seen[stage][at + 1], where)
        if vector is None:
            raise damaged(where, "a stored vector is missing")
        vectors.append(vector)
    return np.stack(vectors).reshape(len(complete), -1)


def bifurcation_samples(
    connection: Connection, stage: str, branches: list[str], acting: bool
) -> tuple[np.ndarray, np.ndarray]:
    """X (M, D_in) and Y (M, branches) of a bifurcation: see ``Database.bifurcation_samples``."""
    rows = connection.query(
        "SELECT e.episode_index, o.state_dim, o.state, o.action_dim, o.action, b.taken "
        "FROM branches AS b JOIN episodes AS e ON e.id = b.episode "
        "JOIN observations AS o ON o.episode = b.episode AND o.stage = b.stage "
        "WHERE e.status IN ('done', 'failed') AND b.stage = ? AND b.kind = 'bifurcation' "
        "ORDER BY e.episode_index",
        (stage,),
    )
    complete = [
        (
            index,
            {stage: (sd, s, ad, a)},
            taken_branches(f"{connection.path}, episode {index}, stage {stage!r}", taken),
        )
        for index, sd, s, ad, a, taken in rows
        if not acting or a is not None
    ]
    if not complete:
        return np.zeros((0, 0)), np.zeros((0, 0))
    pairs = [(index, seen) for index, seen, _ in complete]
    x = _column(connection.path, pairs, stage, 0)
    if acting:
        x = np.concatenate([x, _column(connection.path, pairs, stage, 2)], axis=1)
    y = np.array([[float(b in taken) for b in branches] for _, _, taken in complete])
    return x, y
