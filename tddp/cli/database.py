"""Commands on an episode database: ``export``."""

from __future__ import annotations

from pathlib import Path

import typer

from tddp.cli.common import fail
from tddp.core.errors import TddpError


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
        fail(TddpError("give --csv DIR and/or --json FILE"))
    try:
        if not db.exists():
            raise TddpError(f"{db}: no such database")
        # Output paths first: a refused export (an output that is the database or a file
        # beside it, or not a regular file) does not even open the database.
        if csv is not None:
            check_csv_directory(csv, db)
        if json_path is not None:
            check_json_path(json_path, db)
        with Database(db, readonly=True) as database:
            written = []
            if csv is not None:
                written += database.export_csv(csv)
            if json_path is not None:
                written.append(database.export_json(json_path))
    except (TddpError, OSError) as error:
        fail(error)
    for path in written:
        print(path)
