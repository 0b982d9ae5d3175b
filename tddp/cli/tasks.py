"""Commands on one task file: ``validate``, ``plan`` and ``learn``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import typer
from rich.table import Table

from tddp.cli.common import (
    MAX_EPISODES,
    PluginsOption,
    console,
    episode_rewards,
    fail,
    json_arg,
    load,
    observed_arg,
    state_arg,
)
from tddp.core.errors import TddpError, ValidationError
from tddp.reporting import RewardSummary, number, reward_scale


def validate(
    path: Path = typer.Argument(..., help="Task file (YAML)."),
    plugins: list[str] = PluginsOption,
    environment: bool = typer.Option(True, help="Also build the environment."),
):
    """Check a task file; exit 0 when valid, 1 with located errors.

    Example: tddp validate examples/tutorial-1/slide.yaml
    """
    try:
        task = load(path, plugins)
        if environment and task.spec.environment is not None:
            try:
                task.environment().close()
            except ValidationError:  # already located (environment.truth.* and the like)
                raise
            except (ValueError, TypeError, TddpError) as error:
                raise ValidationError(
                    task.lines.message(
                        ("environment",),
                        f"environment {task.spec.environment['plugin']!r}: {error}",
                    )
                ) from None
    except (TddpError, OSError) as error:
        fail(error)
    console().print(
        f"{path}: valid task {task.name!r} — {len(task.graph.stages)} stages, "
        f"{len(task.graph.processes)} processes",
        markup=False,
        highlight=False,
    )


def plan(
    path: Path = typer.Argument(..., help="Task file (YAML)."),
    stage: str = typer.Option(..., "--stage", "-s", help="Stage to plan from."),
    state: str = typer.Option(
        ..., "--state", help="The stage's state as JSON, e.g. '{\"p\": 0.2}'."
    ),
    observed: str = typer.Option("{}", help="Other known stages' states as JSON."),
    db: Path | None = typer.Option(
        None, "--db", help="Episode database to plan with (models learned from it)."
    ),
    seed: int = typer.Option(0, min=0, help="Random seed of the planner."),
    reuse_db: bool = typer.Option(
        False, "--reuse-db", help="Use a database written by another task definition."
    ),
    plugins: list[str] = PluginsOption,
):
    """Plan the actions of a stage and every later stage; print the plan as JSON.

    The JSON holds "actions" ({stage: {action: value}}), "selections", "value" (the
    predicted J; null when nothing predicts it), "seconds", "iterations", "produced_by"
    (the planner whose actions these are: the task's planner, "random" when it fell
    back, null when no stage from --stage on has an action) and "fallback" (null, or
    {"from": the task's planner, "reason": why it was not used}) and "units" (of the
    actions, where the task declares them).

    Example: tddp plan slide.yaml --stage start --state '{"x": 0.6}' --db runs/slide.sqlite
    """
    try:
        given = state_arg(json_arg(state, "--state"), "--state")
        others = observed_arg(json_arg(observed, "--observed"))
        task = load(path, plugins)
        database = None
        if db is not None:
            from tddp.core.learning import open_database, warm_start

            database = open_database(task, db, reuse=reuse_db, must_exist=True)
            warm_start(task, database)
        outside = task.outside_bounds(stage, given)
        if outside:
            print(
                f"warning: --state of stage {stage!r} lies outside the task's bounds "
                f"({'; '.join(outside)}); the models extrapolate there",
                file=sys.stderr,
            )
        result = task.plan(stage, given, database=database, observed=others, seed=seed)
    except (TddpError, OSError) as error:
        fail(error)
    print(json.dumps(plan_document(stage, result, task), indent=2))


def plan_document(stage: str, result, task=None) -> dict:
    """What `tddp plan` prints: the plan, which planner produced it, and any fallback.

    ``units`` holds the units the task declares for the planned actions (``units:`` of
    its stages), ``{stage: {action: unit}}``; stages without any are left out.
    """
    if not result.actions:
        produced_by, fallback = None, None
    elif result.random:
        produced_by = "random"
        fallback = {"from": result.planner, "reason": result.fallback or "not given"}
    else:
        produced_by, fallback = result.planner, None
    return {
        "stage": stage,
        "actions": result.actions,
        "selections": result.selections,
        "value": result.value if math.isfinite(result.value) else None,
        "seconds": result.seconds,
        "iterations": result.iterations,
        "produced_by": produced_by,
        "fallback": fallback,
        "units": _action_units(task, result.actions) if task is not None else {},
    }


def _action_units(task, actions) -> dict:
    out = {}
    for name, values in actions.items():
        spec = task.spec.stages.get(name)
        declared = {a: spec.units[a] for a in values if spec is not None and a in spec.units}
        if declared:
            out[name] = declared
    return out


def learn(
    path: Path = typer.Argument(..., help="Task file (YAML)."),
    episodes: int = typer.Option(
        ..., "--episodes", "-n", min=0, max=MAX_EPISODES, help="Episodes in the run."
    ),
    db: Path = typer.Option(..., "--db", help="Episode database; resumed when it exists."),
    seed: int = typer.Option(0, min=0, help="Root seed of the run."),
    reuse_db: bool = typer.Option(
        False, "--reuse-db", help="Use a database written by another task definition."
    ),
    warm_start: list[Path] = typer.Option(
        None,
        "--warm-start",
        help="Train the models first on this database's samples (may be repeated).",
    ),
    max_failures: int = typer.Option(
        10,
        "--max-failures",
        min=0,
        help="Stop after this many failed episodes in a row (0: never).",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output."),
    plugins: list[str] = PluginsOption,
):
    """On-line learning: plan, act, observe, learn; resumes a database it finds.

    Example: tddp learn slide.yaml --episodes 30 --db runs/slide.sqlite
    """
    from tddp.core.learning import learn as run

    try:
        task = load(path, plugins)
        result = run(
            task,
            episodes,
            db,
            seed,
            reuse=reuse_db,
            warm=warm_start or None,
            progress=False if quiet else None,
            max_failures=max_failures or None,
        )
    except (TddpError, OSError) as error:
        fail(error)
    failed = sum(e.status == "failed" for e in result.episodes)
    summary = f"{db}: {len(result.episodes)} episodes run, {result.skipped} already done"
    if failed:
        summary += f", {failed} failed"
    print(summary)
    rewards, _ = episode_rewards(db)
    if rewards and not quiet:
        table = Table(
            "episodes",
            "mean reward",
            "min",
            "max",
            title="learning curve",
            caption=reward_scale(task.spec.best_reward),
        )
        for start in range(0, len(rewards), 10):
            block = rewards[start : start + 10]
            summary = RewardSummary.of(block)
            table.add_row(
                f"{start + 1}-{start + len(block)}",
                number(summary.mean),
                number(summary.min),
                number(summary.max),
            )
        console().print(table)
        for line in verdict(rewards, task.spec):
            console().print(line, markup=False, highlight=False)


def verdict(rewards: list[float], spec) -> list[str]:
    """The lines under `tddp learn`'s table: the last 10 episodes judged, and against what.

    The last-10 mean and its failures (reward < 0) with a 95 % Wilson interval, then what
    the task file declares to compare with: ``best_reward`` and ``reward_reference`` (the
    reward reachable in practice, a recorded learning run's score). The core knows no
    task: every reference figure comes from the task file.
    """
    from tddp.experiments.statistics import wilson

    last = rewards[-10:]
    first = len(rewards) - len(last) + 1
    failed = sum(r < 0 for r in last)
    low, high = wilson(failed, len(last))
    lines = [
        f"last {len(last)} episodes ({first}-{len(rewards)}): mean reward "
        f"{RewardSummary.of(last).mean:+.4g}, {failed} of {len(last)} failed (reward < 0; "
        f"95 % Wilson interval {low * 100:.0f}-{high * 100:.0f} %)"
    ]
    reference = spec.reward_reference
    against = []
    if spec.best_reward is not None:
        against.append(f"best possible: {spec.best_reward:.4g}")
    if reference is not None and reference.reachable is not None:
        note = f" ({reference.reachable_note})" if reference.reachable_note else ""
        against.append(f"reachable: about {reference.reachable:.4g}{note}")
    if reference is not None and reference.learned is not None:
        failures = reference.learned_failures
        failed_part = f", {failures * 100:.0f} % failed" if failures is not None else ""
        note = f" ({reference.learned_note})" if reference.learned_note else ""
        against.append(
            f"a learned run: {reference.learned:+.4g} over its last 10 episodes{failed_part}{note}"
        )
    if against:
        lines += ["compare with:", *(f"  {line}" for line in against)]
    return lines
