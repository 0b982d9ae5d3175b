"""``tddp suite``: the bundled suites of task variants (``list``, ``run``)."""

from __future__ import annotations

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
    load_plugins,
)
from tddp.core.errors import TddpError
from tddp.reporting import RECENT, RewardSummary, number, reward_scale, window

app = typer.Typer(no_args_is_help=True, help="Bundled suites of task variants.")


@app.command("list")
def list_suites(plugins: list[str] = PluginsOption):
    """List every suite and its variants, with each variant's task name and description.

    Example: tddp suite list
    """
    from tddp.core import suites
    from tddp.core.task import load_task

    try:
        load_plugins(plugins)
        table = Table("suite", "variant", "task", "description", "from")
        for name, origin in suites.suites().items():
            for variant, source in suites.variants(name).items():
                task = load_task(source)
                table.add_row(name, variant, task.name, task.spec.description, origin)
    except (TddpError, OSError) as error:
        fail(error)
    console().print(table)


@app.command("run")
def run_suite(
    name: str = typer.Argument(..., help="Suite name, e.g. pouring."),
    variant: list[str] = typer.Argument(None, help="Variants to run (default: all)."),
    episodes: int = typer.Option(
        20, "--episodes", "-n", min=0, max=MAX_EPISODES, help="Episodes per variant."
    ),
    out: Path = typer.Option(
        Path("runs/suite"),
        "--out",
        help="Folder for the databases (one per variant; resumed when present).",
    ),
    seed: int = typer.Option(0, min=0, help="Root seed of every run."),
    plugins: list[str] = PluginsOption,
):
    """A short learning run of each variant, then a summary table.

    Example: tddp suite run pouring St5 -n 20 --out runs/suite
    """
    import time

    from tddp.core import suites
    from tddp.core.learning import learn as run
    from tddp.core.task import load_task

    rows = []
    best: set[float | None] = set()
    try:
        load_plugins(plugins)
        available = suites.variants(name)
        chosen = variant or list(available)
        unknown = [v for v in chosen if v not in available]
        if unknown:
            raise TddpError(
                f"suite {name!r} has no variant {unknown[0]!r} (variants: {', '.join(available)})"
            )
        for key in chosen:
            task = load_task(available[key])
            best.add(task.spec.best_reward)
            began = time.perf_counter()
            print(f"{name}/{key}: {episodes} episodes", file=sys.stderr)
            run(task, episodes, out / name / f"{key}.sqlite", seed, progress=None)
            rows.append(
                (key, episode_rewards(out / name / f"{key}.sqlite"), time.perf_counter() - began)
            )
    except (TddpError, OSError) as error:
        fail(error)
    shown = min(RECENT, episodes)  # a run shorter than the window averages all it has
    table = Table(
        "variant",
        "episodes",
        f"first {shown} mean",
        f"last {shown} mean",
        "best",
        "failed",
        "seconds",
        title=f"suite {name}, seed {seed}",
        caption=f"{reward_scale(best.pop() if len(best) == 1 else None)}; the episodes "
        "each mean covers in brackets (the windows overlap below 20 episodes)",
    )
    for key, (rewards, failed), seconds in rows:
        summary = RewardSummary.of(rewards)
        table.add_row(
            key,
            str(len(rewards) + failed),
            f"{number(RewardSummary.of(rewards[:RECENT]).mean)} "
            f"({window(len(rewards), first=True)})",
            f"{number(summary.last10)} ({window(len(rewards), first=False)})",
            number(summary.max),
            str(failed),
            f"{seconds:.1f}",
        )
    console().print(table)
