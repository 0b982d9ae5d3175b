"""The episode runner: the one loop behind [`learn`][tddp.learn] and test episodes.

It runs episodes one after another with one environment, records each as it ends, calls
its callbacks (progress, results) and stops a run whose episodes keep failing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from tddp.core.database import Database
from tddp.core.episode import EpisodeResult, episode_seeds, run_episode
from tddp.core.errors import TddpError
from tddp.core.protocols import Planner
from tddp.core.task import Task
from tddp.reporting import EpisodeCallback

#: Failed episodes in a row after which a run stops (a plugin that always fails).
MAX_FAILURES = 10


def run_episodes(
    task: Task,
    indices: Iterable[int],
    seed: int,
    record: Database,
    *,
    planner: Planner | None = None,
    models: Database | None = None,
    stored_index: Callable[[int], int] | None = None,
    update: bool = True,
    callbacks: Sequence[EpisodeCallback] = (),
    max_failures: int | None = MAX_FAILURES,
) -> list[EpisodeResult]:
    """The episode runner: episodes ``indices`` of a run, each begun, run and recorded.

    The one loop behind [`learn`][tddp.learn] and an experiment's test episodes. One environment
    serves every episode and is closed at the end.

    Args:
        task: the task (its environment and, by default, its planner).
        indices: episode indices; each gives the episode's seeds (`episode_seeds`).
        seed: the run's root seed.
        record: the database each episode is written to.
        planner: the planner plugin (default the task's own).
        models: the database the planner reads (default ``record``).
        stored_index: the index an episode is recorded under (default its own index).
        update: whether the learned models learn from each episode.
        callbacks: objects whose ``on_episode(outcome)`` is called after every episode.
        max_failures: after this many failed episodes in a row the run stops with a
            [`TddpError`][tddp.TddpError] naming the last reason (every episode so far is
            recorded; a resumed run redoes none of them); ``None`` never stops.

    Returns:
        One `EpisodeResult` per index, in order.
    """
    if max_failures is not None and max_failures < 1:
        raise TddpError(f"max_failures must be >= 1 or None, got {max_failures}")
    planner = planner or task.planner()
    env = task.environment()
    outcomes = []
    streak = 0
    try:
        for index in indices:
            stored = index if stored_index is None else stored_index(index)
            episode_id = record.begin_episode(stored, episode_seeds(seed, index)[0])
            outcome = run_episode(
                task,
                env,
                record if models is None else models,
                index,
                seed,
                planner,
                episode_id,
                update=update,
                record=record,
            )
            outcomes.append(outcome)
            for callback in callbacks:
                callback.on_episode(outcome)
            streak = streak + 1 if outcome.status == "failed" else 0
            if max_failures is not None and streak >= max_failures:
                raise TddpError(
                    f"stopped after {streak} failed episodes in a row (the limit, max_failures="
                    f"{max_failures}); the last, episode {outcome.index}: {outcome.reason}"
                )
    finally:
        env.close()
    return outcomes
