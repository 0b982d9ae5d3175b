"""Commands on experiment files and results folders: ``experiment``, ``plot``, ``compare``."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import typer
from rich.table import Table

from tddp.cli.common import PluginsOption, console, fail, load_plugins
from tddp.cli.compare_tables import markdown_table, paired_cells, reach_table
from tddp.cli.folders import only_trials, surface_trials, trials_arg, unscored, window_arg
from tddp.core.errors import TddpError
from tddp.reporting import SCORE_MEANING, number, reward_scale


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


def _workers(name, workers, address, experiment) -> int:
    """The workers the experiment would run on (the local executor's default: the cores)."""
    from tddp.plugins.executors.base import default_workers

    block = _executor_block(name, workers, address, experiment) or experiment.spec.executor
    return int(block.get("workers") or default_workers())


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
    check: bool = typer.Option(
        False, "--check", help="Only validate the file, and estimate its time from one episode."
    ),
    collect: Path | None = typer.Option(
        None,
        "--collect",
        help="A folder to commit: its complete trials seed the results folder, and every "
        "complete trial's result.json is copied into it.",
    ),
    allow_mixed_revisions: bool = typer.Option(
        False,
        "--allow-mixed-revisions",
        help="Run and compare trials run at different tddp revisions (refused otherwise).",
    ),
    reuse: list[Path] = typer.Option(
        [],
        "--reuse",
        help="Another experiment's results folder: its complete on-line trials run at this "
        "revision fill the trials that are the same computation (same task, seed and "
        "episodes); may be repeated.",
    ),
    plot: bool = typer.Option(True, help="Draw the figures into DIR/figures afterwards."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output."),
    plugins: list[str] = PluginsOption,
):
    """Run conditions × trials in parallel; resumes the trials a results folder lacks.

    Example: tddp experiment tasks/pouring/experiments/fig7.yaml --workers 2
    --collect paper/fig7
    """
    from tddp.experiments import load_experiment, plot_results, run_experiment
    from tddp.experiments.schema import folder_name

    try:
        load_plugins(plugins)
        spec = load_experiment(path)
        if check:
            print(
                f"{path}: valid {spec.spec.kind} experiment {spec.name!r} — "
                f"{len(spec.conditions)} conditions × {spec.spec.trials} trials"
            )
            from tddp.experiments.estimate import estimate

            print(estimate(spec, _workers(executor, workers, address, spec)).line())
            return
        directory = out or Path("runs") / folder_name(spec.name, "experiment")
        report = run_experiment(
            spec,
            directory,
            _executor_block(executor, workers, address, spec),
            plugins=plugins,
            progress=False if quiet else None,
            collect=collect,
            allow_mixed_revisions=allow_mixed_revisions,
            reuse=reuse,
        )
        written = plot_results(directory) if plot and not report.failed else []
    except (TddpError, OSError) as error:
        fail(error)
    print(
        f"{directory}: {len(report.ran)} trials run, {len(report.skipped)} already "
        f"complete, {len(report.failed)} failed ({report.seconds:.1f} s)"
    )
    if report.reused:
        print(
            f"{len(report.reused)} of the complete trials were copied from the same "
            "computation in a --reuse folder (their result.json says which: reused_from)"
        )
    for condition, trial, error in report.failed:
        last = error.strip().splitlines()[-1] if error.strip() else "?"
        print(f"  {condition} #{trial}: {last}", file=sys.stderr)
    if collect is not None:
        print(f"{collect}: every complete trial's result.json collected")
    if report.results:
        _condition_table(
            spec.name,
            spec.spec.kind,
            [c.name for c in spec.conditions],
            report.results,
            report.revisions,
            allow_mixed_revisions,
        )
    for figure in written:
        print(figure)
    failed_everywhere = unscored(report.results)
    for condition, reason in failed_everywhere.items():
        print(
            f"warning: condition {condition!r}: every episode of its trials failed "
            f"(the first: {reason}); it has no score",
            file=sys.stderr,
        )
    if report.results and len(failed_everywhere) == len({r["condition"] for r in report.results}):
        print(
            "error: every episode of every trial failed, so nothing was learned or compared "
            "(the reasons are above and in each trial's result.json)",
            file=sys.stderr,
        )
        raise typer.Exit(1)
    if report.failed:
        raise typer.Exit(1)


def _condition_table(
    name: str,
    kind: str,
    conditions: list[str],
    results,
    revisions=(),
    allow_mixed: bool = False,
    window: tuple[int, int] | None = None,
    baseline: str | None = None,
) -> None:
    """Per condition: the trial scores' mean ± SE and the paired difference from the first.

    The rows are comparison.csv's (tddp.experiments.comparison), which also holds the
    failure rates with their Wilson intervals.
    """
    from tddp.experiments.comparison import comparison_rows
    from tddp.experiments.revisions import short
    from tddp.experiments.statistics import MIN_PAIRS
    from tddp.experiments.summary import best_reward

    baseline = baseline or conditions[0]
    order = {c: n for n, c in enumerate(conditions)}
    rows = sorted(
        comparison_rows(results, baseline, allow_mixed, window),
        key=lambda r: (order.get(r["condition"], 0), r["model_set"]),
    )
    offline = kind == "offline"
    table = Table(
        "condition",
        *(["model set"] if offline else []),
        "trials",
        "mean score ± SE",
        f"difference from {baseline} [95 % CI]",
        "wins/losses",
        title=f"experiment {name}: score per condition, at "
        + (
            f"revision {short(revisions[0])}"
            if len(revisions) == 1
            else f"revisions {', '.join(map(short, revisions))} (mixed)"
        ),
        caption=(
            f"score = a trial's mean total reward over its episodes {window[0]}-{window[1]}"
            if window
            else SCORE_MEANING[kind]
        )
        + f"; {reward_scale(best_reward(results))}; "
        "SE = sample SD / √trials; differences paired by trial, bootstrap interval; "
        "comparison.csv adds failure rates",
    )
    for row in rows:
        se = row["se_score"]
        spread = f" ± {number(se)}" if math.isfinite(se) else ""
        difference, wins = paired_cells(row, number)
        table.add_row(
            row["condition"],
            *([row["model_set"]] if offline else []),
            str(row["trials"]),
            number(row["mean_score"]) + spread,
            difference,
            wins,
        )
    fewest = min((r["trials"] for r in rows), default=0)
    if fewest < MIN_PAIRS:  # before the table, which then gives no intervals
        sys.stdout.flush()
        print(
            f"warning: {fewest} trial(s) per condition; with fewer than {MIN_PAIRS} the "
            "conditions cannot be compared, so no interval is given (set trials: "
            f"{MIN_PAIRS} or more in the experiment file)",
            file=sys.stderr,
            flush=True,
        )
    console().print(table)


def plot_command(
    directory: Path = typer.Argument(..., help="Results folder of `tddp experiment`."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Figure folder (DIR/figures)."),
    stage: str | None = typer.Option(None, help="Surface: the stage J is estimated at."),
    x: str | None = typer.Option(None, "--x", help="Surface: first dimension of the stage."),
    y: str | None = typer.Option(None, "--y", help="Surface: second dimension."),
    trials: str | None = typer.Option(
        None,
        "--trials",
        help="Surface: the trials drawn, one row each: numbers and ranges separated by commas "
        "(e.g. 0,1,2 or 0-2), or all.",
    ),
    plugins: list[str] = PluginsOption,
):
    """Figures from a results folder: bars (off-line), learning curves, J surfaces.

    Example: tddp plot runs/fig8 --stage x1 --x rcv_x --y pour_x --trials 0,1,2
    """
    from tddp.experiments import plot_results

    try:
        load_plugins(plugins)
        surface = {k: v for k, v in {"stage": stage, "x": x, "y": y}.items() if v is not None}
        if trials is not None:
            surface["trials"] = surface_trials(trials_arg(trials), directory)
        written = plot_results(directory, out, surface=surface or None)
    except (TddpError, OSError) as error:
        fail(error)
    for figure in written:
        print(figure)


def compare_command(
    directory: Path = typer.Argument(
        ..., help="Results folder of `tddp experiment`, or a collection (--collect)."
    ),
    episodes: str | None = typer.Option(
        None,
        "--episodes",
        help="On-line: judge each trial on this window of episodes, FIRST-LAST (1-based, "
        "inclusive), instead of its last 10.",
    ),
    baseline: str | None = typer.Option(
        None, "--baseline", help="The condition the others are paired with (default: the first)."
    ),
    markdown: bool = typer.Option(
        False, "--markdown", help="Print a Markdown table with every statistic."
    ),
    allow_mixed_revisions: bool = typer.Option(
        False,
        "--allow-mixed-revisions",
        help="Compare trials run at different tddp revisions (refused otherwise).",
    ),
    reach: float | None = typer.Option(
        None,
        "--reach",
        help="On-line: instead, count the episodes each trial needs until its trailing mean "
        "reward reaches this level (sample efficiency).",
    ),
    reach_window: int = typer.Option(
        10, "--reach-window", help="Episodes in the trailing mean of --reach."
    ),
    trials: str | None = typer.Option(
        None,
        "--trials",
        help="Only these trials of every condition: numbers and ranges separated by commas "
        "(e.g. 0-7), or all.",
    ),
):
    """Compare the conditions of a results folder: scores, failure rates, paired differences.

    The statistics of comparison.csv (docs/experiments.md), over any window of episodes;
    with --reach, the episodes each condition needs to reach a reward level.

    Example: tddp compare paper/fig8 --episodes 21-30 --baseline Sum/Grad/NoNoise
    """
    from tddp.experiments.comparison import comparison_rows, folder_results

    try:
        window = window_arg(episodes) if episodes is not None else None
        order, results = folder_results(directory)
        if trials is not None:
            order, results = only_trials(order, results, trials_arg(trials), directory)
        if baseline is not None and baseline not in order:
            raise TddpError(
                f"--baseline {baseline!r}: no complete trial of it in {directory} "
                f"(conditions: {', '.join(order)})"
            )
        if reach is not None:
            if window is not None:
                raise TddpError("--reach counts from the first episode; drop --episodes")
            from tddp.experiments.reach import reach_rows

            rows = reach_rows(
                results, reach, reach_window, baseline or order[0], allow_mixed_revisions
            )
        else:
            rows = comparison_rows(results, baseline or order[0], allow_mixed_revisions, window)
    except (TddpError, OSError) as error:
        fail(error)
    if reach is not None:
        reach_table(directory.name, rows, reach, reach_window, baseline or order[0], markdown)
        return
    rank = {name: n for n, name in enumerate(order)}
    rows.sort(key=lambda r: (rank[r["condition"]], r["model_set"]))
    judged = f"episodes {window[0]}-{window[1]}" if window else None
    if markdown:
        print(markdown_table(rows, baseline or order[0], judged))
        return
    revisions = sorted({r for row in rows for r in row["revisions"].split()})
    _condition_table(
        directory.name,
        results[0]["kind"],
        order,
        results,
        revisions,
        allow_mixed_revisions,
        window,
        baseline or order[0],
    )
