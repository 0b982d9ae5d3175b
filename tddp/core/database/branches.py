"""The ``branches`` table: the skill each selection chose and the branches each
bifurcation took, and the samples a bifurcation model learns from."""

from __future__ import annotations

import json

import numpy as np

from tddp.core.database.connection import Connection
from tddp.core.database.samples import bifurcation_samples, taken_branches


class BranchRecords(Connection):
    """The branch records of [`tddp.Database`][tddp.Database]: recorded and read back."""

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
