"""Commands on the installation and a new project: ``plugins`` and ``new-task``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from tddp.cli.common import PluginsOption, console, fail, load_plugins, plain
from tddp.core import registry
from tddp.core.errors import TddpError


def plugins(plugins: list[str] = PluginsOption):
    """List every registered plugin by kind, with where it came from.

    Example: tddp plugins --plugins my_plugins.py
    """
    try:
        load_plugins(plugins)
    except (TddpError, OSError) as error:
        fail(error)
    table = Table("kind", "name", "from", "description")
    for entry in registry.entries():
        table.add_row(entry.kind, entry.name, entry.origin, plain(entry.factory.__doc__ or ""))
    console().print(table)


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
        fail(error)
    for path in paths:
        print(path)
    print(f"next: tddp validate {paths[0]} --plugins {paths[1]}")
