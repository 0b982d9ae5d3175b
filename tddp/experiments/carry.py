"""Complete trials carried between a results folder and a folder that can be committed.

A results folder (``runs/<name>``) holds databases and is not kept in git; a *collection*
holds only what the statistics need, every complete trial's result.json, at the same
relative path (``trials/<condition>/<trial>/result.json``) plus the experiment file:

    collection/experiment.yaml
    collection/trials/<condition>/<trial>/result.json

`collect` copies a trial there when it is complete (its result.json, written last and
atomically, reads as the trial's own: same key); `seed` copies complete trials back into
a results folder that lacks them, so that a run on another machine resumes after them.
A result.json written for another definition of the trial is refused, in either
direction; a trial already in the destination is kept, never overwritten.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tddp.core.errors import TddpError
from tddp.core.files import atomic_open, read_json
from tddp.experiments.items import TrialItem
from tddp.experiments.trials import RESULT


def trial_path(root: Path, item: TrialItem) -> Path:
    """Where ``item``'s result.json lives under a results folder or a collection."""
    return Path(root) / "trials" / item.folder / str(item.trial) / RESULT


def read_result(path: Path, item: TrialItem) -> dict[str, Any] | None:
    """The complete result of ``item`` at ``path``; None when absent or unreadable (a
    file being written is never read: it is renamed into place whole); a `TddpError`
    when it belongs to another definition of the trial."""
    try:
        result = read_json(path, "a trial's result")
    except (OSError, TddpError):  # missing, special, too deep or large, not JSON
        return None
    if not isinstance(result, dict):
        return None
    if result.get("key") != item.key:
        raise TddpError(
            f"{path} was written by another definition of condition {item.condition!r} "
            "(its task, seed or episodes differ); keep it apart (another folder) or delete it"
        )
    if result.get("condition") != item.condition or result.get("trial") != item.trial:
        raise TddpError(
            f"{path} holds trial {result.get('trial')!r} of {result.get('condition')!r}, "
            f"not trial {item.trial} of {item.condition!r}"
        )
    return result


def _copy(result: dict[str, Any], target: Path, item: TrialItem) -> bool:
    """Write ``result`` to ``target`` unless a result of the trial is there already."""
    if target.exists() and read_result(target, item) is not None:
        return False
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(target) as handle:
        json.dump(result, handle, indent=1)
    return True


def collect(directory: Path, collection: Path, items: list[TrialItem], text: str) -> int:
    """Copy every complete trial of results folder ``directory`` into ``collection``
    (and the experiment file's ``text``); returns how many were new there."""
    collection = Path(collection)
    collection.mkdir(parents=True, exist_ok=True)
    with atomic_open(collection / "experiment.yaml") as handle:
        handle.write(text)
    copied = 0
    for item in items:
        result = read_result(trial_path(directory, item), item)
        if result is not None:
            copied += _copy(result, trial_path(collection, item), item)
    return copied


def collect_one(result: dict[str, Any], collection: Path, item: TrialItem) -> bool:
    """Copy one trial's fresh ``result`` into ``collection``."""
    return _copy(result, trial_path(collection, item), item)


def seed(collection: Path, directory: Path, items: list[TrialItem]) -> int:
    """Copy the complete trials of ``collection`` that ``directory`` lacks into it (the
    trial's folder gets its result.json only); returns how many."""
    if not Path(collection).is_dir():
        return 0
    copied = 0
    for item in items:
        result = read_result(trial_path(collection, item), item)
        if result is not None:
            copied += _copy(result, trial_path(directory, item), item)
    return copied
