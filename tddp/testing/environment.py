"""``check_environment``: the environment protocol, exercised through a whole episode.

Modelled on Gymnasium's environment checker: ``reset`` and ``step`` return finite state
vectors of the declared shapes for known stages, the same seed and actions give the
same episode, and a malformed action is refused with a [`TddpError`][tddp.TddpError]
(an [`EpisodeFailure`][tddp.EpisodeFailure] included) rather than any other exception.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tddp.core.errors import TddpError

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


def _observed(task, observed: Any, where: str, seen: dict[str, np.ndarray]) -> None:
    if not isinstance(observed, dict):
        _fail(f"{where} returned {type(observed).__name__}, expected a dict stage -> state")
    for name, state in observed.items():
        if name not in task.graph.stages:
            _fail(f"{where} observed {name!r}, which is not a stage of task {task.name!r}")
        if name in seen:
            _fail(f"{where} observed stage {name!r} a second time in one episode")
        info = task.graph.stages[name]
        vector = np.asarray(state, dtype=float)
        if vector.shape != (info.dim,):
            _fail(
                f"{where}: the state of {name!r} has shape {vector.shape}, expected ({info.dim},)"
            )
        if not np.all(np.isfinite(vector)):
            _fail(f"{where}: the state of {name!r} is not finite: {vector.tolist()}")
        seen[name] = vector.copy()


def _episode(task, env, seed: int, rng: np.random.Generator, report: EnvironmentReport):
    """One episode with actions uniform within the bounds; {stage: state} and the actions."""
    seen: dict[str, np.ndarray] = {}
    _observed(task, env.reset(seed), f"reset({seed})", seen)
    actions = {}
    while True:
        pending = [
            s for s in task.graph.order if s in seen and task.graph.stages[s].action_dim
            and s not in actions
        ]  # fmt: skip
        if not pending:
            break
        stage = pending[0]
        bounds = task.graph.stages[stage].action_bounds
        actions[stage] = rng.uniform(bounds[:, 0], bounds[:, 1])
        _observed(task, env.step(stage, actions[stage].copy()), f"step({stage!r})", seen)
        report.steps += 1
    missing = [s for s in task.graph.order if s not in seen]
    if missing:
        _fail(f"the episode of seed {seed} ended without observing {missing}")
    return seen, actions


def check_environment(
    task: Task, block: Mapping[str, Any] | None = None, *, seed: int = 0
) -> EnvironmentReport:
    """Check the task's environment; raise AssertionError on a failure.

    Runs the episode of ``seed`` twice with the same actions (uniform within the bounds)
    and requires identical observations; then sends an action of the wrong shape and one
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
                seen: dict[str, np.ndarray] = {}
                _observed(task, env.reset(seed), f"reset({seed})", seen)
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
