"""The ``states`` table: a component's state (e.g. the planner's reference states) as it
is after each episode, so that a resumed run continues where the uninterrupted one would."""

from __future__ import annotations

import io

import numpy as np

from tddp.core.database.connection import Connection
from tddp.core.database.records import damaged


class StateRecords(Connection):
    """The component states of [`tddp.Database`][tddp.Database]: recorded and read back."""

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
