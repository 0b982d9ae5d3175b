"""The episode database exported as CSV files or one JSON document, each written atomically."""

from __future__ import annotations

import contextlib
import csv
import json
import stat
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

from tddp.core.database import reads
from tddp.core.database.connection import Connection
from tddp.core.database.paths import check_not_the_database, special_kind
from tddp.core.database.records import (
    EpisodeRow,
    Observation,
    PlanRow,
    json_number,
    json_vector,
)
from tddp.core.database.schema import SCHEMA_VERSION
from tddp.core.errors import DatabaseError
from tddp.core.files import atomic_open

CSV_FILES = ("episodes.csv", "observations.csv", "plans.csv", "branches.csv")


def records(
    connection: Connection,
) -> Iterator[
    tuple[EpisodeRow, dict[str, Observation], list[PlanRow], dict[str, tuple[str, list[str]]]]
]:
    """Every episode with its observations, plans and branches, read in one snapshot."""
    with connection.snapshot():
        for row in reads.episodes(connection):
            yield (
                row,
                reads.observations(connection, row.id),
                reads.plans(connection, row.id),
                reads.branches(connection, row.id),
            )


def check_csv_directory(directory, database=None) -> Path:
    """``directory`` as a Path, or a DatabaseError when it cannot hold the CSV files.

    With ``database`` (its path), a CSV file that would replace the database or a file
    beside it is refused too.
    """
    directory = _check_directory(Path(directory), "CSV files")
    for name in CSV_FILES:
        _check_output(directory / name, database)
    return directory


def check_json_path(path, database=None) -> Path:
    """``path`` as a Path, or a DatabaseError when no JSON file can be written there.

    With ``database`` (its path), the database itself or a file beside it is refused.
    """
    path = Path(path)
    if path.is_dir():
        raise DatabaseError(
            f"cannot export JSON to {path}: it is a directory. Pass a file path such as "
            f"{path / 'episodes.json'}."
        )
    _check_directory(path.parent, "JSON")
    _check_output(path, database)
    return path


def _check_directory(directory: Path, what: str) -> Path:
    for parent in (directory, *directory.parents):
        if parent.exists():
            if not parent.is_dir():
                raise DatabaseError(
                    f"cannot export {what} into {directory}: {parent} is a file, not a "
                    "directory. Pass a directory path."
                )
            break
    return directory


def _check_output(path: Path, database) -> None:
    """An export replaces only a regular file or a new path, and never its database."""
    try:
        mode = path.stat().st_mode
    except OSError:  # a new path (or one the write will report)
        mode = None
    if mode is not None and not stat.S_ISREG(mode):
        raise DatabaseError(
            f"cannot export to {path}: it is {special_kind(mode)}, not a regular file, and an "
            "export replaces the file it writes. Pass the path of a regular file."
        )
    if database is not None:
        check_not_the_database(path, Path(database))


def to_csv(connection: Connection, directory) -> list[Path]:
    """Write episodes.csv, observations.csv, plans.csv and branches.csv into ``directory``."""
    directory = check_csv_directory(directory, connection.path)
    directory.mkdir(parents=True, exist_ok=True)
    names = CSV_FILES
    headers = (
        ["id", "index", "task_name", "task_hash", "seed", "status", "reason",
         "total_reward", "started", "ended"],
        ["episode", "index", "stage", "state", "action", "reward"],
        ["episode", "index", "stage", "planner", "value", "seconds", "iterations"],
        ["episode", "index", "stage", "kind", "taken"],
    )  # fmt: skip
    paths = [directory / name for name in names]
    with contextlib.ExitStack() as stack:
        # All the files are replaced, or none: an error leaves the old ones.
        files = [stack.enter_context(atomic_open(path, newline="")) for path in paths]
        writers = [csv.writer(file) for file in files]
        for writer, header in zip(writers, headers, strict=True):
            writer.writerow(header)
        for row, observations, plans, branches in records(connection):
            writers[0].writerow(["" if value is None else value for value in asdict(row).values()])
            for seen in observations.values():
                writers[1].writerow(
                    [row.id, row.index, seen.stage, json.dumps(json_vector(seen.state)),
                     "" if seen.action is None else json.dumps(json_vector(seen.action)),
                     "" if seen.reward is None else seen.reward]
                )  # fmt: skip
            for plan in plans:
                writers[2].writerow(
                    [row.id, row.index, plan.stage, plan.planner, plan.value, plan.seconds,
                     plan.iterations]
                )  # fmt: skip
            for stage, (kind, taken) in branches.items():
                writers[3].writerow([row.id, row.index, stage, kind, json.dumps(taken)])
    return paths


def to_json(connection: Connection, created: tuple[str | None, str | None], path) -> Path:
    """Write every episode, with its observations, plans and branches, as one JSON document.

    ``created``: the task name and hash the file was created for (its ``meta``).
    """
    path = check_json_path(path, connection.path)
    path.parent.mkdir(parents=True, exist_ok=True)
    episodes = []
    for row, observations, plans, branches in records(connection):
        record = asdict(row)
        record["total_reward"] = json_number(row.total_reward)
        record["started"], record["ended"] = json_number(row.started), json_number(row.ended)
        record["observations"] = [
            {
                "stage": seen.stage,
                "state": json_vector(seen.state),
                "action": json_vector(seen.action),
                "reward": json_number(seen.reward),
            }
            for seen in observations.values()
        ]
        record["plans"] = [
            {**asdict(plan), "value": json_number(plan.value),
             "seconds": json_number(plan.seconds)}
            for plan in plans
        ]  # fmt: skip
        record["branches"] = [
            {"stage": stage, "kind": kind, "taken": taken}
            for stage, (kind, taken) in branches.items()
        ]
        episodes.append(record)
    document = {
        "schema_version": SCHEMA_VERSION,
        "task_name": created[0],
        "task_hash": created[1],
        "episodes": episodes,
    }
    with atomic_open(path) as file:
        json.dump(document, file, indent=1, allow_nan=False)
    return path
