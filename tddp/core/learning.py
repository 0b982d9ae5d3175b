"""The on-line learning loop: plan, act, observe, learn (Sec. II-G, IV-B).

[`learn`][tddp.learn] runs the episodes of a run that its database does not hold yet
through the episode runner (`tddp.core.runner`; one episode is `tddp.core.episode`).
Every episode's seed is derived from the root seed and the episode's index, and models
are rebuilt from the database on resume in episode order (`warm_start`), so a resumed
run gives exactly what an uninterrupted run gives. Each finished episode is committed
atomically; an episode interrupted midway is redone from its start.

`EpisodeResult`, `episode_seeds`, `run_episode`, `run_episodes` and `MAX_FAILURES` are
importable from here as well as from their own modules.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from tddp.core.database import Database
from tddp.core.episode import EpisodeResult, episode_seeds, run_episode
from tddp.core.errors import DatabaseError, TddpError
from tddp.core.faults import blamed
from tddp.core.protocols import StatefulPlanner
from tddp.core.runner import MAX_FAILURES, run_episodes
from tddp.core.task import Task
from tddp.reporting import EpisodeCallback, EpisodeProgress, mode_of

__all__ = [
    "MAX_FAILURES",
    "EpisodeResult",
    "Result",
    "episode_seeds",
    "learn",
    "open_database",
    "run_episode",
    "run_episodes",
    "warm_start",
]

log = logging.getLogger("tddp.learn")


@dataclass
class Result:
    """What [`learn`][tddp.learn] did: one `EpisodeResult` per episode index run now."""

    episodes: list[EpisodeResult] = field(default_factory=list)
    skipped: int = 0  # already in the database
    database: str = ""

    @property
    def rewards(self) -> list[float]:
        return [e.total_reward for e in self.episodes if e.total_reward is not None]

    @property
    def note(self) -> str:
        """What a run that ran nothing did instead ("" when it ran episodes)."""
        if self.episodes or not self.skipped:
            return ""
        return (
            f"nothing to run: {self.database} already holds episodes 1-{self.skipped}; "
            "ask for more episodes to continue it"
        )

    def __repr__(self) -> str:
        failed = sum(e.status == "failed" for e in self.episodes)
        text = (
            f"Result(episodes=<{len(self.episodes)} run, {failed} failed>, "
            f"skipped={self.skipped}, database={self.database!r}"
        )
        return text + (f", note={self.note!r})" if self.note else ")")


def open_database(
    task: Task, database: Database | str | Path, reuse: bool = False, must_exist: bool = False
) -> Database:
    if isinstance(database, Database):
        return database
    path = Path(database)
    if must_exist and not path.exists():
        raise TddpError(f"{path}: no such database")
    if must_exist:  # a database only read from (plan --db, --warm-start) is never written
        return Database(path, task_name=task.name, task_hash=task.hash, reuse=reuse, readonly=True)
    if not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    return Database(path, task_name=task.name, task_hash=task.hash, reuse=reuse)


def warm_start(task: Task, database: Database) -> int:
    """Add every process sample of ``database`` to the task's learned models; returns count."""
    added = 0
    for process in task.graph.processes:
        if not process.model.learned:
            continue
        inputs, outputs = database.samples(
            list(process.inputs), process.output, list(process.action_slices)
        )
        if len(inputs) == 0:
            continue
        ctx = process.context
        if inputs.shape[1] != ctx.input_dim or outputs.shape[1] != ctx.output_dim:
            raise TddpError(
                f"{database.path}: samples of process {ctx.name} have {inputs.shape[1]} inputs "
                f"and {outputs.shape[1]} outputs; this task expects {ctx.input_dim} and "
                f"{ctx.output_dim}"
            )
        with blamed("model", process.model, f"process {ctx.name} (warm start)"):
            process.model.update(inputs, outputs)
        added += len(inputs)
    for name, info in task.graph.branchings.items():
        if info.selection or not getattr(info.model, "learned", False):
            continue
        acting = bool(task.graph.stages[name].action_dim)
        inputs, outputs = database.bifurcation_samples(name, list(info.branches), acting)
        if len(inputs) == 0:
            continue
        if inputs.shape[1] != info.context.input_dim:
            raise TddpError(
                f"{database.path}: samples of the bifurcation at {name!r} have "
                f"{inputs.shape[1]} inputs; this task expects {info.context.input_dim}"
            )
        info.model.update(inputs, outputs)
        added += len(inputs)
    return added


def learn(
    task: Task,
    episodes: int,
    database: Database | str | Path,
    seed: int = 0,
    *,
    reuse: bool = False,
    warm: list[Database | str | Path] | None = None,
    planner=None,
    progress: bool | None = None,
    callback: Callable[[EpisodeResult], None] | None = None,
    max_failures: int | None = MAX_FAILURES,
) -> Result:
    """Run episodes ``0 .. episodes-1`` of a run, skipping those already in ``database``.

    Args:
        warm: databases whose samples train the models before this run's own (the
            paper's Fig. 7 plans with models learned beforehand).
        progress: ``True`` a rich progress bar, ``False`` nothing, ``None`` (default) the
            bar when stderr is a terminal and plain log lines otherwise.
        max_failures: failed episodes in a row after which the run stops with a
            [`TddpError`][tddp.TddpError] (see `run_episodes`); ``None`` never stops.
    """
    if episodes < 0:
        raise TddpError(f"episodes must be >= 0, got {episodes}")
    db = open_database(task, database, reuse=reuse)
    try:
        for other in warm or []:
            other_db = open_database(task, other, reuse=True, must_exist=True)
            try:
                warm_start(task, other_db)
            finally:
                if other_db is not other:
                    other_db.close()
        return _learn(task, episodes, db, seed, planner, progress, callback, database, max_failures)
    finally:
        if db is not database:  # opened here from a path: closed here
            db.close()


def _learn(task, episodes, db, seed, planner, progress, callback, given, max_failures) -> Result:
    warm_start(task, db)
    finished = db.done_indices()
    _check_seed(db, seed)
    # Lazily: a huge episode count costs nothing before its episodes run.
    skipped = sum(1 for i in finished if 0 <= i < episodes)
    todo = (i for i in range(episodes) if i not in finished)
    result = Result(skipped=skipped, database=str(getattr(db, "path", given)))
    if skipped == episodes:
        log.warning(result.note)
        return result
    planner = planner or task.planner()
    carried = db.latest_state("planner")
    if carried is not None and isinstance(planner, StatefulPlanner):
        with blamed("planner", planner, f"restore from {db.path}"):
            planner.restore(carried)
    recent = [row.total_reward for row in db.episodes("done")]
    bar = EpisodeProgress(episodes, result.skipped, mode_of(progress), recent)
    hooks: list[EpisodeCallback] = [bar]
    if callback is not None:
        hooks.append(_FunctionCallback(callback))
    with bar:
        result.episodes = run_episodes(
            task, todo, seed, db, planner=planner, callbacks=hooks, max_failures=max_failures
        )
    return result


def _check_seed(db: Database, seed: int) -> None:
    """Refuse to resume a run with another root seed than the one it was started with.

    Each episode's environment seed derives from the root seed and its index
    (`episode_seeds`), so the stored seeds tell which root seed a run used.
    """
    for row in db.episodes():
        if row.index < 0:  # no run writes one; SeedSequence would refuse it with a traceback
            raise DatabaseError(
                f"{db.path}: episode index {row.index} is negative; the database is damaged"
            )
        if row.seed != episode_seeds(seed, row.index)[0]:
            raise TddpError(
                f"{db.path}: episode {row.index + 1} was run with another root seed than "
                f"--seed {seed}; resume with the seed the run was started with, or give "
                "another database (or delete this one) to start afresh"
            )


@dataclass
class _FunctionCallback:
    function: Callable[[EpisodeResult], None]

    def on_episode(self, outcome: EpisodeResult) -> None:
        self.function(outcome)
