"""The ``tddp`` command line (typer, rich).

Every command is a short function over the public surface, in a module by what it works
on; this module makes the app and lists the commands in the order help shows them:

* ``tddp.cli.common``: help rendering, output, errors, argument checks;
* ``tddp.cli.tasks``: ``validate``, ``plan``, ``learn`` (one task file);
* ``tddp.cli.project``: ``plugins``, ``new-task`` (the installation, a new project);
* ``tddp.cli.database``: ``export`` (an episode database);
* ``tddp.cli.suite``: ``suite list``, ``suite run`` (bundled suites of task variants);
* ``tddp.cli.experiments``: ``experiment``, ``plot`` (experiment files, results folders).

The console script ``tddp``, ``python -m tddp`` and ``python -m tddp.cli`` all run
[`main`][tddp.cli.main]. For the commands that run episodes (`PINNED_COMMANDS`) it first
applies the reproducible mode (`tddp.core.reproducible`): numpy is loaded by then, so it
starts the command again with the mode's environment (once; ``TDDP_REPRODUCIBLE=0`` turns
it off).
"""

from __future__ import annotations

import sys

import typer

from tddp.cli import database, experiments, project, suite, tasks
from tddp.cli.common import command_logging, errors, metavar
from tddp.core import reproducible

PINNED_COMMANDS = frozenset({"learn", "plan", "experiment", "suite"})
"""The commands that run in the reproducible mode (they run or plan episodes)."""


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
    ctx: typer.Context,
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Plan and learn through temporally decomposed dynamics."""
    command_logging(ctx)


app.command()(tasks.validate)
app.command()(project.plugins)
app.command()(tasks.plan)
app.command()(tasks.learn)
app.command()(database.export)
app.command("new-task")(project.new_task)
app.add_typer(suite.app, name="suite")
app.command()(experiments.experiment)
app.command("plot")(experiments.plot_command)
app.command("compare")(experiments.compare_command)


def main() -> None:
    """Console entry point."""
    if _command(sys.argv[1:]) in PINNED_COMMANDS:
        reproducible.reexec(sys.argv[1:])
    try:
        app()
    except KeyboardInterrupt:
        errors.print("interrupted")
        sys.exit(130)


def _command(argv: list[str]) -> str | None:
    """The command word of ``argv`` (the first argument not an option), if any."""
    return next((word for word in argv if not word.startswith("-")), None)


__all__ = ["app", "main", "metavar"]
