"""``check_environment``: the environment protocol, exercised through a whole episode.

Modelled on Gymnasium's environment checker: ``reset`` and ``step`` return finite state
vectors of the declared shapes for known stages, the same seed and actions give the
same episode, and a malformed action is refused with a [`TddpError`][tddp.TddpError]
(an [`EpisodeFailure`][tddp.EpisodeFailure] included) rather than any other exception.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tddp.core.cursor import EpisodeCursor
from tddp.core.errors import EpisodeFailure, TddpError

if TYPE_CHECKING:
    from tddp.core.task import Task


@dataclass
class EnvironmentReport:
    """What [`check_environment`][tddp.testing.check_environment] ran; every check it
    names passed."""

    stages: list[str] = field(default_factory=list)  # observed, in order
    steps: int = 0
    checks: list[str] = field(default_factory=list)


def _fail(what: str) -> None:
    raise AssertionError(f"check_environment: {what}")


def _observed(
    cursor: EpisodeCursor, where: str, call: Callable[..., dict[str, np.ndarray]], *args: Any
) -> None:
    """Run one environment call through the cursor, which checks what it observed; fail
    on anything malformed and on a stage observed a second time."""
    before = set(cursor.states)
    try:
        observed = call(*args)
    except EpisodeFailure as failure:
        _fail(f"{where}: {failure.reason}")
    again = sorted(before & set(observed))
    if again:
        _fail(f"{where} observed stage {again[0]!r} a second time in one episode")


def _episode(task, env, seed: int, rng: np.random.Generator, report: EnvironmentReport):
    """One episode with actions uniform within the bounds and skills uniform among a
    selecting stage's; {stage: state} and the actions."""
    cursor = EpisodeCursor(task.graph, env)
    _observed(cursor, f"reset({seed})", cursor.reset, seed)
    while (stage := cursor.next_stage()) is not None:
        info = task.graph.stages[stage]
        if info.action_dim and stage not in cursor.actions:
            action = rng.uniform(info.action_bounds[:, 0], info.action_bounds[:, 1])
            _observed(cursor, f"step({stage!r})", cursor.act, stage, action.copy())
            cursor.actions[stage] = action
            report.steps += 1
        else:
            skills = task.graph.branchings[stage].branches
            skill = skills[int(rng.integers(len(skills)))]
            _observed(cursor, f"select({stage!r})", cursor.select, stage, skill)
    missing = cursor.unobserved()
    if missing:
        _fail(f"the episode of seed {seed} ended without observing {missing}")
    return {s: v.copy() for s, v in cursor.states.items()}, dict(cursor.actions)


def check_environment(
    task: Task, block: Mapping[str, Any] | None = None, *, seed: int = 0
) -> EnvironmentReport:
    """Check the task's environment; raise AssertionError on a failure.

    Runs the episode of ``seed`` twice with the same actions (uniform within the bounds;
    skills uniform among a selecting stage's) through the episode cursor
    (`tddp.core.cursor`, the learning loop's checks of what is observed) and requires
    identical observations; then sends an action of the wrong shape and one
    with a NaN, each right after a reset, and requires a TddpError.

    Args:
        task: the [`Task`][tddp.Task] whose stages the environment observes.
        block: an environment block to check instead of the task's own.
        seed: the episode seed.

    Returns:
        An [`EnvironmentReport`][tddp.testing.EnvironmentReport] naming the checks run.
    """
    report = EnvironmentReport()
    env = task.environment(block)
    try:
        first, actions = _episode(task, env, seed, np.random.default_rng(0), report)
        report.stages = list(first)
        report.checks += ["shapes", "finite", "every stage observed"]
        again, _ = _episode(task, env, seed, np.random.default_rng(0), report)
        for name, state in first.items():
            if not np.array_equal(state, again[name]):
                _fail(
                    f"seed {seed} gave different states of {name!r} in two runs with the same "
                    f"actions: {state.tolist()} and {again[name].tolist()}"
                )
        report.checks.append("deterministic for a seed")
        stage = next(iter(actions), None)
        if stage is not None:
            dim = task.graph.stages[stage].action_dim
            for label, bad in (
                ("of the wrong shape", np.zeros(dim + 1)),
                ("with a NaN", np.full(dim, np.nan)),
            ):
                cursor = EpisodeCursor(task.graph, env)
                _observed(cursor, f"reset({seed})", cursor.reset, seed)
                try:
                    env.step(stage, bad)
                except TddpError:
                    continue
                except Exception as error:
                    _fail(
                        f"step({stage!r}) with an action {label} raised {type(error).__name__}: "
                        f"{error}; raise a tddp.TddpError (or EpisodeFailure) that says what "
                        "was wrong"
                    )
                _fail(f"step({stage!r}) accepted an action {label}: {bad.tolist()}")
            report.checks.append("bad actions refused")
    finally:
        env.close()
    return report
