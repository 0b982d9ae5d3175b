"""Trials of other experiments that are the same computation: reused, not run again.

Two trials are the same computation when their *definition* is equal: the resolved task
(every condition override merged in), the seed, the kind, the on-line or off-line
settings and the plugin modules — everything the key hashes except the experiment's and
the condition's names. Fig. 8's Sum/Grad and Fig. 9's St5/Sum/Grad are one: the same
task and seeds, so the same episodes (a run is deterministic for its seed). Reusing one
copies its database and its result.json, renamed to the new trial and marked
``reused_from``, instead of simulating the episodes again.

Only on-line trials are reused (an off-line trial's result points to its model
databases), and only trials run at the same revision as this checkout: a trial of another
revision is another computation as far as the revision rule (`tddp.experiments.revisions`)
is concerned.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

from tddp.core.errors import TddpError
from tddp.core.files import atomic_open, read_json
from tddp.experiments.items import TrialItem
from tddp.experiments.trials import RESULT


def _definition(seed: Any, kind: Any, configuration: dict[str, Any]) -> str:
    data = {
        "seed": seed,
        "kind": kind,
        "task": configuration.get("task"),
        "online": configuration.get("online"),
        "offline": configuration.get("offline"),
        "plugins": configuration.get("plugins"),
    }
    canonical = json.dumps(data, sort_keys=True, default=repr)
    return hashlib.sha256(canonical.encode()).hexdigest()


def item_definition(item: TrialItem) -> str:
    """The definition of a trial to run (what its result would record)."""
    configuration = {
        "task": item.task,
        "online": item.online,
        "offline": None if item.offline is None else item.offline.public(),
        "plugins": list(item.plugins),
    }
    return _definition(item.seed, item.kind, json.loads(json.dumps(configuration, default=repr)))


def result_definition(result: dict[str, Any]) -> str | None:
    """The definition a complete result.json records; None when it lacks one."""
    configuration = result.get("configuration")
    if not isinstance(configuration, dict):
        return None
    return _definition(result.get("seed"), result.get("kind"), configuration)


def index(sources: list[Path], revision: str | None) -> dict[str, Path]:
    """Complete on-line trials under the results folders ``sources`` that were run at
    ``revision`` and have their database: definition → trial folder (the first found)."""
    found: dict[str, Path] = {}
    for source in sources:
        source = Path(source)
        if not (source / "trials").is_dir():
            raise TddpError(f"--reuse {source}: not a results folder (it has no trials/)")
        for path in sorted(source.glob(f"trials/*/*/{RESULT}")):
            try:
                result = read_json(path, "a trial's result")
            except (OSError, TddpError):
                continue
            if not isinstance(result, dict) or result.get("kind") != "online":
                continue
            if revision is None or result.get("git") != revision:
                continue
            if not (path.parent / str(result.get("database", "db.sqlite"))).is_file():
                continue
            definition = result_definition(result)
            if definition is not None:
                found.setdefault(definition, path.parent)
    return found


def reuse(sources: list[Path], revision: str | None, todo: list[TrialItem]) -> list[TrialItem]:
    """Fill every trial of ``todo`` that has the same computation under ``sources`` from
    it; returns the trials filled. A trial folder that holds anything is left alone (an
    interrupted trial resumes from its own database)."""
    found = index(sources, revision)
    filled = []
    for item in todo:
        origin = found.get(item_definition(item))
        directory = Path(item.directory)
        if origin is None or (directory.exists() and any(directory.iterdir())):
            continue
        result = read_json(origin / RESULT, "a trial's result")
        directory.mkdir(parents=True, exist_ok=True)
        database = str(result.get("database", "db.sqlite"))
        shutil.copyfile(origin / database, directory / database)
        result.update(
            experiment=item.experiment,
            condition=item.condition,
            trial=item.trial,
            key=item.key,
            reused_from={
                "experiment": result.get("experiment"),
                "condition": result.get("condition"),
                "trial": result.get("trial"),
                "folder": str(origin),
            },
        )
        with atomic_open(directory / RESULT) as handle:  # last: the trial is complete
            json.dump(result, handle, indent=1)
        filled.append(item)
    return filled
