"""The episode database: every observed state, action, reward and plan, durable on disk.

This is the "database" of the paper (Sec. II-E, II-F): PlanGD's initial guess and the
reference-state updates draw action samples from it, and the process models learn from the
(inputs, outputs) samples it holds. It is one SQLite file (standard-library ``sqlite3``) in
WAL mode, so several processes may read and write it at once.

Durability: [`Database.begin_episode`][tddp.Database.begin_episode] commits a ``running``
row; observations and plans are buffered in memory;
[`Database.finish_episode`][tddp.Database.finish_episode] writes them together with the
final status in one ``BEGIN IMMEDIATE`` transaction. A process killed at any point therefore leaves
either a finished episode with all its records or a ``running`` row with none, and
``begin_episode`` on that index deletes the row and starts the episode over.

Vectors are stored as little-endian float64 BLOBs with their dimension, so reading them back
gives bitwise-identical arrays. Schema and guarantees: ``docs/database.md``.

The package is split by concern: ``schema`` (tables and version), ``records`` (the rows
read back and the vector encoding), ``paths`` (what a database path may be, checked before
SQLite opens it), ``connection`` (the SQLite connection: queries, snapshots, transactions,
error translation), ``opening`` (the schema created or checked before anything is
written), ``writes`` (the buffered episode writes), ``reads`` (the queries), ``samples``
(a process's (inputs, outputs) samples, laid out by `tddp.core.layout`), ``export`` (CSV
and JSON) and ``store``: the [`Database`][tddp.Database], which owns a ``Connection`` and
calls into the others.
"""

from tddp.core.database.records import EpisodeRow, Observation, PlanRow
from tddp.core.database.schema import FINISHED, SCHEMA_VERSION, STATUSES
from tddp.core.database.store import Database

__all__ = [
    "FINISHED",
    "SCHEMA_VERSION",
    "STATUSES",
    "Database",
    "EpisodeRow",
    "Observation",
    "PlanRow",
]
