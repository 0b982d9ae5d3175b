"""The episode store: [`Database`][tddp.Database], one class over the per-table modules.

Its methods are written in ``writes`` (episodes, observations, plans), ``reads`` (their
queries and the process samples), ``branches`` and ``states`` (those two tables), on the
connection of ``connection``; this module adds the constructor and the export.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from tddp.core.database import export
from tddp.core.database.branches import BranchRecords
from tddp.core.database.reads import EpisodeReads
from tddp.core.database.records import Buffer
from tddp.core.database.states import StateRecords
from tddp.core.database.writes import EpisodeWrites


class Database(EpisodeWrites, StateRecords, BranchRecords, EpisodeReads):
    """The episode store on one SQLite file.

    ``Database(path, task_name, task_hash)`` creates the file when it is missing and records
    the task; opening a file created for another task hash raises
    [`DatabaseError`][tddp.DatabaseError] unless ``reuse=True``. ``readonly=True`` never
    writes. ``timeout`` (seconds) is how long a statement waits for another process's lock
    before failing.
    """

    def __init__(
        self,
        path,
        task_name: str | None = None,
        task_hash: str | None = None,
        reuse: bool = False,
        readonly: bool = False,
        timeout: float = 30.0,
    ):
        self.path = Path(path)
        self.readonly = readonly
        self.timeout = float(timeout)
        self._buffers: dict[int, Buffer] = {}
        self._connection: sqlite3.Connection | None = None
        self._connection = self._connect()
        try:
            self._prepare(task_name, task_hash, reuse)
        except BaseException:
            self._connection.close()
            self._connection = None
            raise

    # -- export ----------------------------------------------------------------------------

    def export_csv(self, directory) -> list[Path]:
        """Write episodes.csv, observations.csv and plans.csv into ``directory``.

        Vectors are JSON lists; missing values are empty cells. Returns the three paths.
        """
        return export.to_csv(self, directory)

    def export_json(self, path) -> Path:
        """Write every episode, with its observations and plans, as one JSON document.

        Non-finite numbers (NaN, infinities) are written as null, to keep the file strict JSON.
        """
        return export.to_json(self, path)
