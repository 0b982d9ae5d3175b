"""The episode store: [`Database`][tddp.Database], which owns one
[`Connection`][tddp.core.database.connection.Connection] and one
[`Recorder`][tddp.core.database.writes.Recorder] of the episodes it is writing.

Each method is one call into the module that does it: ``opening`` (the schema and the
checks before anything is written), ``writes``, ``reads``, ``samples`` and ``export``,
all of them on the connection's public methods.
"""

from __future__ import annotations

from pathlib import Path
from typing import Self

import numpy as np
from numpy.typing import ArrayLike

from tddp.core.database import export, opening, reads, samples
from tddp.core.database.connection import Connection
from tddp.core.database.records import EpisodeRow, Observation, PlanRow
from tddp.core.database.writes import Recorder


class Database:
    """The episode store on one SQLite file.

    ``Database(path, task_name, task_hash)`` creates the file when it is missing and records
    the task; opening a file created for another task hash raises
    [`DatabaseError`][tddp.DatabaseError] unless ``reuse=True``. ``readonly=True`` never
    writes. ``timeout`` (seconds) is how long a statement waits for another process's lock
    before failing. Only a regular file (or a new path) is opened, and a file opened for
    writing is checked whole (SQLite's integrity check, its types) before anything is
    written to it.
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
        self._connection = Connection(path, readonly=readonly, timeout=timeout)
        try:
            tasks = opening.prepare(self._connection, task_name, task_hash, reuse)
        except BaseException:
            self._connection.close()
            raise
        self.created_task_name, self.created_task_hash = tasks.created_name, tasks.created_hash
        self.task_name, self.task_hash = tasks.name, tasks.hash
        self._recorder = Recorder(self._connection, tasks.name, tasks.hash)

    @property
    def connection(self) -> Connection:
        """The SQLite connection: ``query(sql, parameters)``, ``snapshot()``, ``transaction()``."""
        return self._connection

    @property
    def path(self) -> Path:
        """The database file."""
        return self._connection.path

    @property
    def readonly(self) -> bool:
        """Whether this handle only reads."""
        return self._connection.readonly

    @property
    def timeout(self) -> float:
        """Seconds a statement waits for another connection's lock."""
        return self._connection.timeout

    # -- writing ---------------------------------------------------------------------------

    def begin_episode(self, index: int, seed: int) -> int:
        """Insert (and commit) a ``running`` row for episode ``index``; return its id.

        A ``running`` row with the same index, left by a run that was killed, is deleted
        with its observations and plans first, so the episode is redone from scratch.
        """
        return self._recorder.begin(index, seed)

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
        self._recorder.observe(episode, stage, state, action, reward)

    def record_plan(
        self, episode: int, stage: str, planner: str, value: float, seconds: float, iterations: int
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
        self._recorder.plan(episode, stage, planner, value, seconds, iterations)

    def record_state(self, episode: int, name: str, arrays: dict[str, np.ndarray]) -> None:
        """Buffer the state of a component as it is after this episode.

        Written with the episode by `finish_episode`; `latest_state` returns the one of
        the last finished episode, so a resumed run continues exactly where the
        uninterrupted one would be (planners keep reference states across episodes).

        Args:
            episode: the episode id from `begin_episode`.
            name: the component, e.g. ``"planner"``.
            arrays: its state, ``{key: array}`` (stored as an npz file, no pickle).
        """
        self._recorder.state(episode, name, arrays)

    def record_branch(self, episode: int, stage: str, kind: str, taken: list[str]) -> None:
        """Buffer which successors of ``stage`` the episode took.

        Args:
            episode: the episode id from `begin_episode`.
            stage: a selecting or bifurcating stage.
            kind: ``"selection"`` (the skill chosen) or ``"bifurcation"`` (the branches
                that happened; possibly none, possibly several).
            taken: the successor stages taken.
        """
        self._recorder.branch(episode, stage, kind, taken)

    def finish_episode(
        self,
        episode: int,
        status: str = "done",
        reason: str | None = None,
        total_reward: float | None = None,
    ) -> None:
        """Write the buffered records and the final status in ONE transaction.

        If it fails, nothing of it is written and the buffer is kept, so it can be
        called again.

        Args:
            episode: the episode id from `begin_episode`.
            status: ``"done"`` or ``"failed"``.
            reason: why a failed episode failed.
            total_reward: the episode's total reward (``None`` when it failed).
        """
        self._recorder.finish(episode, status, reason, total_reward)

    # -- reading ---------------------------------------------------------------------------

    def episodes(self, status: str | None = None) -> list[EpisodeRow]:
        """Every episode (or those with ``status``), ordered by index."""
        return reads.episodes(self._connection, status)

    def episode(self, episode: int) -> EpisodeRow:
        """The episode with id ``episode``."""
        return reads.episode(self._connection, episode)

    def done_indices(self) -> set[int]:
        """Indices of the finished episodes (done or failed): a resumed run skips them."""
        return reads.done_indices(self._connection)

    def best_episodes(self, k: int, min_reward: float | None = None) -> list[EpisodeRow]:
        """The ``k`` done episodes of highest total reward (ties: lower index first).

        Episodes without a reward are left out; ``min_reward`` leaves out lower ones.
        """
        return reads.best_episodes(self._connection, k, min_reward)

    def observations(self, episode: int) -> dict[str, Observation]:
        """Stage name -> what was observed there, in the order the stages were recorded."""
        return reads.observations(self._connection, episode)

    def plans(self, episode: int) -> list[PlanRow]:
        """The planner calls of an episode, in the order they were recorded."""
        return reads.plans(self._connection, episode)

    def branches(self, episode: int) -> dict[str, tuple[str, list[str]]]:
        """``{stage: (kind, successors taken)}`` of one episode, in stage-name order."""
        return reads.branches(self._connection, episode)

    def latest_state(self, name: str) -> dict[str, np.ndarray] | None:
        """The state ``name`` recorded with the finished episode of the highest index."""
        return reads.latest_state(self._connection, name)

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
        return samples.process_samples(self._connection, inputs, output, action_stages)

    def bifurcation_samples(
        self, stage: str, branches: list[str], acting: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """The samples of a bifurcation model: X (M, D [+ A]) the stage's state (then its
        action when ``acting``), Y (M, len(branches)) 1 where the branch was taken, else 0.

        One row per finished episode, in index order, that recorded the stage's outcome.
        """
        return samples.bifurcation_samples(self._connection, stage, branches, acting)

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check``: ``"ok"`` or the problems found, one a line."""
        return reads.integrity_check(self._connection)

    # -- export ----------------------------------------------------------------------------

    def export_csv(self, directory) -> list[Path]:
        """Write episodes.csv, observations.csv, plans.csv and branches.csv into ``directory``.

        Vectors are JSON lists; missing values are empty cells. Returns the four paths.
        Each file is replaced atomically; one that is the database or a file beside it,
        or that is not a regular file, is refused before anything is written.
        """
        return export.to_csv(self._connection, directory)

    def export_json(self, path) -> Path:
        """Write every episode, with its observations, plans and branches, as one JSON document.

        Non-finite numbers (NaN, infinities) are written as null, to keep the file strict
        JSON. The file is replaced atomically; the database itself, a file beside it, or
        a path that is not a regular file is refused before anything is written.
        """
        created = (self.created_task_name, self.created_task_hash)
        return export.to_json(self._connection, created, path)

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Close the file. Episodes begun and not finished stay ``running`` (redone on resume)."""
        self._connection.close()
        self._recorder.buffers.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        connection = self._connection
        state = "closed" if connection.closed else ("read-only" if self.readonly else "open")
        return f"Database({str(self.path)!r}, task_name={self.task_name!r}, {state})"
