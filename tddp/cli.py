"""The ``tddp`` command line (typer, rich).

Every command is a short function over the public surface; typer's declared options,
help texts and the argument checks make up most of the module (about 690 lines).
"""

from __future__ import annotations

import json
import math
import re
import sys
import typing
from pathlib import Path

import typer
import typer.core
from rich.console import Console
from rich.table import Table

from tddp.core import registry
from tddp.core.errors import TddpError, ValidationError
from tddp.reporting import (
    RECENT,
    SCORE_MEANING,
    RewardSummary,
    number,
    reward_scale,
    window,
)


def metavar(param) -> str | None:
    """How help shows an option's value: INTEGER, FLOAT, PATH or TEXT; nothing for a flag.

    Shared with the generated CLI page (docs/scripts/gen_pages.py), so both read alike.
    """
    if getattr(param, "is_flag", False):
        return None
    annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    for arg in typing.get_args(annotation) or (annotation,):
        if typing.get_origin(arg) is list:
            arg = typing.get_args(arg)[0]
        if arg is not type(None) and isinstance(arg, type):
            return {"int": "INTEGER", "float": "FLOAT", "Path": "PATH"}.get(arg.__name__, "TEXT")
    return "TEXT"


# typer >= 0.2x prints Python annotations (<bool>, <list[str]>) in help; these CLI-style
# names replace them for every option and argument of this app.
# The usage line likewise shows an argument as NAME (required) or [NAME], not {name}.
for _kind in (typer.core.TyperOption, typer.core.TyperArgument):
    _kind.display_type_rich = lambda self, ctx: metavar(self)


def _usage_name(self) -> str:
    name = self.name.upper() if self.required else f"[{self.name.upper()}]"
    return name + ("..." if self.nargs != 1 else "")


typer.core.TyperArgument._usage_display_name = _usage_name


def _version(show: bool) -> None:
    if show:
        from importlib.metadata import version

        print(f"tddp {version('tddp')}")
        raise typer.Exit()


app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Plan and learn through temporally decomposed dynamics.",
)


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Plan and learn through temporally decomposed dynamics."""


errors = Console(stderr=True)


def _console() -> Console:
    """Rich output on a terminal; when piped, lines as long as their content, never wrapped.

    Made per call so that the check sees the stream of the moment (tests swap it).
    """
    if sys.stdout.isatty():
        return Console()
    return Console(width=100_000, soft_wrap=True, no_color=True)


def _plain(doc: str) -> str:
    """A docstring's first line without reST/markdown markup (``x``, [`x`][y], `x`)."""
    first = doc.strip().splitlines()[0] if doc.strip() else ""
    first = re.sub(r"\[`([^`]+)`\]\[[^\]]*\]", r"\1", first)
    return re.sub(r"`+([^`]+)`+", r"\1", first)


PluginsOption = typer.Option(
    None,
    "--plugins",
    "-p",
    help="A plugin module (file path or dotted name) to import first; may be repeated.",
)


def _load_plugins(modules: list[str] | None) -> None:
    registry.load_modules(modules)


def _fail(error: Exception) -> None:
    if isinstance(error, OSError):
        # A path that is a directory, a file, missing or not writable: say which and why.
        where = error.filename if error.filename is not None else "?"
        why = error.strerror or str(error)
        if isinstance(error, FileExistsError | NotADirectoryError):
            why += " (a file is where a directory is needed; pass a directory path)"
        elif isinstance(error, IsADirectoryError):
            why += " (a directory is where a file is needed; pass a file path)"
        print(f"error: {where}: {why}", file=sys.stderr)
    elif isinstance(error, ValidationError):
        for problem in error.problems[:20]:
            print(problem, file=sys.stderr)
        if len(error.problems) > 20:
            print(f"... and {len(error.problems) - 20} more problems", file=sys.stderr)
    else:
        print(f"error: {error}", file=sys.stderr)
    raise typer.Exit(1)


def _load(path: Path, plugins: list[str] | None):
    from tddp.core.task import load_task

    _load_plugins(plugins)
    return load_task(path)


@app.command()
def validate(
    path: Path = typer.Argument(..., help="Task file (YAML)."),
    plugins: list[str] = PluginsOption,
    environment: bool = typer.Option(True, help="Also build the environment."),
):
    """Check a task file; exit 0 when valid, 1 with located errors.

    Example: tddp validate examples/tutorial-1/slide.yaml
    """
    try:
        task = _load(path, plugins)
        if environment and task.spec.environment is not None:
            try:
                task.environment().close()
            except (ValueError, TypeError, TddpError) as error:
                raise ValidationError(
                    task.lines.message(
                        ("environment",),
                        f"environment {task.spec.environment['plugin']!r}: {error}",
                    )
                ) from None
    except (TddpError, OSError) as error:
        _fail(error)
    _console().print(
        f"{path}: valid task {task.name!r} — {len(task.graph.stages)} stages, "
        f"{len(task.graph.processes)} processes",
        markup=False,
        highlight=False,
    )


@app.command()
def plugins(plugins: list[str] = PluginsOption):
    """List every registered plugin by kind, with where it came from.

    Example: tddp plugins --plugins my_plugins.py
    """
    try:
        _load_plugins(plugins)
    except (TddpError, OSError) as error:
        _fail(error)
    table = Table("kind", "name", "from", "description")
    for entry in registry.entries():
        table.add_row(entry.kind, entry.name, entry.origin, _plain(entry.factory.__doc__ or ""))
    _console().print(table)


def _json_arg(text: str, what: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise TddpError(f"{what} is not valid JSON: {error.msg} at column {error.colno}") from None
    except RecursionError:
        raise TddpError(f"{what} is nested too deeply to be a state") from None


def _state_arg(value, what: str):
    """A state as JSON: ``{dimension: number}`` or ``[number, ...]``, every number finite."""
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = list(enumerate(value))
    else:
        raise TddpError(
            f"{what} must be a JSON object {{dimension: number}} or a list of numbers, "
            f"got {json.dumps(value)[:80]}"
        )
    for key, entry in items:
        if isinstance(entry, bool) or not isinstance(entry, int | float):
            raise TddpError(f"{what}: {key!r} must be a number, got {json.dumps(entry)[:80]}")
        if not math.isfinite(entry):
            raise TddpError(f"{what}: {key!r} must be finite, got {entry}")
    return value


def _observed_arg(value) -> dict:
    if not isinstance(value, dict):
        raise TddpError(
            "--observed must be a JSON object {stage: state}, got " + json.dumps(value)[:80]
        )
    return {stage: _state_arg(state, f"--observed[{stage!r}]") for stage, state in value.items()}


@app.command()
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

    Example: tddp plan slide.yaml --stage start --state '{"x": 0.6}' --db runs/slide.sqlite
    """
    try:
        given = _state_arg(_json_arg(state, "--state"), "--state")
        others = _observed_arg(_json_arg(observed, "--observed"))
        task = _load(path, plugins)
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
        _fail(error)
    print(
        json.dumps(
            {
                "stage": stage,
                "actions": result.actions,
                "selections": result.selections,
                "value": result.value if math.isfinite(result.value) else None,
                "seconds": result.seconds,
                "iterations": result.iterations,
                # The task's planner; "random_fallback" says whether it was bypassed.
                "planner": result.planner,
                "random_fallback": result.random,
                "fallback_reason": result.fallback or None,
            },
            indent=2,
        )
    )


@app.command()
def learn(
    path: Path = typer.Argument(..., help="Task file (YAML)."),
    episodes: int = typer.Option(..., "--episodes", "-n", min=0, help="Episodes in the run."),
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
        task = _load(path, plugins)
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
        _fail(error)
    failed = sum(e.status == "failed" for e in result.episodes)
    summary = f"{db}: {len(result.episodes)} episodes run, {result.skipped} already done"
    if failed:
        summary += f", {failed} failed"
    print(summary)
    rewards, _ = _rewards(db)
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
        _console().print(table)


@app.command()
def export(
    db: Path = typer.Argument(..., help="Episode database."),
    csv: Path | None = typer.Option(None, "--csv", help="Directory for CSV files."),
    json_path: Path | None = typer.Option(None, "--json", help="JSON file to write."),
):
    """Export an episode database to CSV files and/or JSON.

    Example: tddp export runs/slide.sqlite --csv runs/slide-csv --json runs/slide.json
    """
    from tddp.core.database import Database
    from tddp.core.database.export import check_csv_directory, check_json_path

    if csv is None and json_path is None:
        _fail(TddpError("give --csv DIR and/or --json FILE"))
    try:
        if not db.exists():
            raise TddpError(f"{db}: no such database")
        # Output paths first: a refused export does not even open the database.
        if csv is not None:
            check_csv_directory(csv)
        if json_path is not None:
            check_json_path(json_path)
        with Database(db, readonly=True) as database:
            written = []
            if csv is not None:
                written += database.export_csv(csv)
            if json_path is not None:
                written.append(database.export_json(json_path))
    except (TddpError, OSError) as error:
        _fail(error)
    for path in written:
        print(path)


@app.command("new-task")
def new_task(
    name: str = typer.Argument(..., help="Task name; also the files' stem."),
    directory: Path = typer.Option(Path("."), "--dir", "-d", help="Folder to write into."),
):
    """Write a commented task-file skeleton NAME.yaml and a plugin module NAME_plugins.py.

    Example: tddp new-task reach --dir tasks
    """
    from tddp.scaffold import new_task as write

    try:
        paths = write(name, directory)
    except (TddpError, OSError) as error:
        _fail(error)
    for path in paths:
        print(path)
    print(f"next: tddp validate {paths[0]} --plugins {paths[1]}")


suite_app = typer.Typer(no_args_is_help=True, help="Bundled suites of task variants.")
app.add_typer(suite_app, name="suite")


@suite_app.command("list")
def suite_list(plugins: list[str] = PluginsOption):
    """List every suite and its variants, with each variant's task name and description.

    Example: tddp suite list
    """
    from tddp.core import suites
    from tddp.core.task import load_task

    try:
        _load_plugins(plugins)
        table = Table("suite", "variant", "task", "description", "from")
        for name, origin in suites.suites().items():
            for variant, source in suites.variants(name).items():
                task = load_task(source)
                table.add_row(name, variant, task.name, task.spec.description, origin)
    except (TddpError, OSError) as error:
        _fail(error)
    _console().print(table)


@suite_app.command("run")
def suite_run(
    name: str = typer.Argument(..., help="Suite name, e.g. pouring."),
    variant: list[str] = typer.Argument(None, help="Variants to run (default: all)."),
    episodes: int = typer.Option(20, "--episodes", "-n", min=0, help="Episodes per variant."),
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
        _load_plugins(plugins)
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
            rows.append((key, _rewards(out / name / f"{key}.sqlite"), time.perf_counter() - began))
    except (TddpError, OSError) as error:
        _fail(error)
    table = Table(
        "variant",
        "episodes",
        f"first {RECENT} mean",
        f"last {RECENT} mean",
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
    _console().print(table)


def _rewards(path: Path) -> tuple[list[float], int]:
    from tddp.core.database import Database

    with Database(path, readonly=True) as database:
        rows = database.episodes()
    rewards = [r.total_reward for r in rows if r.status == "done" and r.total_reward is not None]
    return rewards, sum(r.status == "failed" for r in rows)


def _executor_block(name, workers, address, experiment) -> dict | None:
    """The executor block: the experiment's own, with the command line's choices over it."""
    if name is None and workers is None and address is None:
        return None
    block = dict(experiment.spec.executor)
    if name is not None and name != block.get("plugin"):
        block = {"plugin": name}
    if workers is not None:
        block["workers"] = workers
    if address is not None:
        block["address"] = address
    return block


@app.command()
def experiment(
    path: Path = typer.Argument(..., help="Experiment file (YAML)."),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="Results folder (default runs/<experiment name>)."
    ),
    executor: str | None = typer.Option(
        None, "--executor", "-e", help="Executor plugin: local, dask or ray."
    ),
    workers: int | None = typer.Option(None, "--workers", "-w", help="Parallel workers."),
    address: str | None = typer.Option(
        None, "--address", help="Scheduler or cluster address (dask, ray)."
    ),
    check: bool = typer.Option(False, "--check", help="Only validate the experiment file."),
    plot: bool = typer.Option(True, help="Draw the figures into DIR/figures afterwards."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output."),
    plugins: list[str] = PluginsOption,
):
    """Run conditions × trials in parallel; resumes the trials a results folder lacks.

    Example: tddp experiment tasks/pouring/experiments/fig7.yaml --workers 2
    """
    from tddp.experiments import load_experiment, plot_results, run_experiment
    from tddp.experiments.schema import folder_name

    try:
        _load_plugins(plugins)
        spec = load_experiment(path)
        if check:
            print(
                f"{path}: valid {spec.spec.kind} experiment {spec.name!r} — "
                f"{len(spec.conditions)} conditions × {spec.spec.trials} trials"
            )
            return
        directory = out or Path("runs") / folder_name(spec.name, "experiment")
        report = run_experiment(
            spec,
            directory,
            _executor_block(executor, workers, address, spec),
            plugins=plugins,
            progress=False if quiet else None,
        )
        written = plot_results(directory) if plot and not report.failed else []
    except (TddpError, OSError) as error:
        _fail(error)
    print(
        f"{directory}: {len(report.ran)} trials run, {len(report.skipped)} already "
        f"complete, {len(report.failed)} failed ({report.seconds:.1f} s)"
    )
    for condition, trial, error in report.failed:
        last = error.strip().splitlines()[-1] if error.strip() else "?"
        print(f"  {condition} #{trial}: {last}", file=sys.stderr)
    if report.results:
        _condition_table(spec, report.results)
    for figure in written:
        print(figure)
    if report.failed:
        raise typer.Exit(1)


def _condition_table(spec, results) -> None:
    """Per condition: the trial scores' mean ± SE and the paired difference from the first.

    The rows are comparison.csv's (tddp.experiments.comparison), which also holds the
    failure rates with their Wilson intervals.
    """
    from tddp.experiments.comparison import comparison_rows
    from tddp.experiments.summary import best_reward

    baseline = spec.conditions[0].name
    order = {c.name: n for n, c in enumerate(spec.conditions)}
    rows = sorted(
        comparison_rows(results, baseline),
        key=lambda r: (order.get(r["condition"], 0), r["model_set"]),
    )
    offline = spec.spec.kind == "offline"
    table = Table(
        "condition",
        *(["model set"] if offline else []),
        "trials",
        "mean score ± SE",
        f"difference from {baseline} [95 % CI]",
        "wins/losses",
        title=f"experiment {spec.name}: score per condition",
        caption=f"{SCORE_MEANING[spec.spec.kind]}; {reward_scale(best_reward(results))}; "
        "SE = sample SD / √trials; differences paired by trial, bootstrap interval; "
        "comparison.csv adds failure rates",
    )
    for row in rows:
        se = row["se_score"]
        spread = f" ± {number(se)}" if math.isfinite(se) else ""
        difference = wins = ""
        if row.get("baseline"):
            difference = (
                f"{number(row['difference'])} [{number(row['difference_low'])}, "
                f"{number(row['difference_high'])}]"
            )
            wins = f"{row['wins']}/{row['losses']}"
        table.add_row(
            row["condition"],
            *([row["model_set"]] if offline else []),
            str(row["trials"]),
            number(row["mean_score"]) + spread,
            difference,
            wins,
        )
    _console().print(table)
    fewest = min((r["trials"] for r in rows), default=0)
    if fewest < 3:
        print(
            f"warning: {fewest} trial(s) per condition; with fewer than 3 the conditions "
            "cannot be compared (set trials: 3 or more in the experiment file)",
            file=sys.stderr,
        )


@app.command("plot")
def plot_command(
    directory: Path = typer.Argument(..., help="Results folder of `tddp experiment`."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Figure folder (DIR/figures)."),
    stage: str | None = typer.Option(None, help="Surface: the stage J is estimated at."),
    x: str | None = typer.Option(None, "--x", help="Surface: first dimension of the stage."),
    y: str | None = typer.Option(None, "--y", help="Surface: second dimension."),
    plugins: list[str] = PluginsOption,
):
    """Figures from a results folder: bars (off-line), learning curves, J surfaces.

    Example: tddp plot runs/fig7 --stage x1 --x rcv_x --y pour_x
    """
    from tddp.experiments import plot_results

    try:
        _load_plugins(plugins)
        surface = {k: v for k, v in {"stage": stage, "x": x, "y": y}.items() if v is not None}
        written = plot_results(directory, out, surface=surface or None)
    except (TddpError, OSError) as error:
        _fail(error)
    for figure in written:
        print(figure)


def main() -> None:
    """Console entry point."""
    try:
        app()
    except KeyboardInterrupt:
        errors.print("interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()
