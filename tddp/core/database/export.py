"""The episode database exported as CSV files or one JSON document, each written atomically."""

from __future__ import annotations

import contextlib
import csv
import json
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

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

if TYPE_CHECKING:
    from tddp.core.database.store import Database


def records(
    database: Database,
) -> Iterator[
    tuple[EpisodeRow, dict[str, Observation], list[PlanRow], dict[str, tuple[str, list[str]]]]
]:
    """Every episode with its observations, plans and branches, read in one snapshot."""
    with database._translated("reading"):
        database._db.execute("BEGIN")  # one snapshot for the whole export
        try:
            for row in database.episodes():
                yield (
                    row,
                    database.observations(row.id),
                    database.plans(row.id),
                    database.branches(row.id),
                )
        finally:
            database._db.execute("COMMIT")


def check_csv_directory(directory) -> Path:
    """``directory`` as a Path, or a DatabaseError when it cannot hold the CSV files."""
    directory = Path(directory)
    for parent in (directory, *directory.parents):
        if parent.exists():
            if not parent.is_dir():
                raise DatabaseError(
                    f"cannot export CSV files into {directory}: {parent} is a file, not a "
                    "directory. Pass a directory path."
                )
            break
    return directory


def check_json_path(path) -> Path:
    """``path`` as a Path, or a DatabaseError when no JSON file can be written there."""
    path = Path(path)
    if path.is_dir():
        raise DatabaseError(
            f"cannot export JSON to {path}: it is a directory. Pass a file path such as "
            f"{path / 'episodes.json'}."
        )
    check_csv_directory(path.parent)
    return path


def to_csv(database: Database, directory) -> list[Path]:
    """Write episodes.csv, observations.csv, plans.csv and branches.csv into ``directory``."""
    directory = check_csv_directory(directory)
    directory.mkdir(parents=True, exist_ok=True)
    names = ("episodes.csv", "observations.csv", "plans.csv", "branches.csv")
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
        for row, observations, plans, branches in records(database):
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


def to_json(database: Database, path) -> Path:
    """Write every episode, with its observations, plans and branches, as one JSON document."""
    path = check_json_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    episodes = []
    for row, observations, plans, branches in records(database):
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
        "task_name": database.created_task_name,
        "task_hash": database.created_task_hash,
        "episodes": episodes,
    }
    with atomic_open(path) as file:
        json.dump(document, file, indent=1, allow_nan=False)
    return path
