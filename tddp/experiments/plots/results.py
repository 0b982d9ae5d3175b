"""A results folder of `tddp experiment` read back: the experiment and its trials' results."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tddp.core import files
from tddp.core.errors import TddpError
from tddp.experiments.trials import RESULT


def load_results(directory: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The resolved experiment and every complete trial's result, in condition order."""
    directory = Path(directory)
    meta = directory / "experiment.json"
    if not meta.is_file():
        raise TddpError(f"{directory}: not a results folder of `tddp experiment` (no {meta.name})")
    experiment = read_json(meta)
    conditions = experiment.get("conditions")
    if not isinstance(conditions, list) or not all(
        isinstance(c, dict) and isinstance(c.get("folder"), str) and "name" in c for c in conditions
    ):
        raise TddpError(
            f"{meta}: malformed (its 'conditions' must be a list of objects with 'name' and "
            "'folder'); rerun `tddp experiment` into this folder to rewrite it"
        )
    results = []
    for condition in conditions:
        folder = directory / "trials" / Path(condition["folder"]).name
        trials = [p for p in folder.glob(f"*/{RESULT}") if p.parent.name.isdigit()]
        for path in sorted(trials, key=lambda p: int(p.parent.name)):
            results.append(read_json(path))
    if not results:
        raise TddpError(f"{directory}: no complete trial yet (no trials/*/*/{RESULT})")
    return experiment, results


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object written by `tddp experiment`, or a TddpError saying why it is not one."""
    try:
        value = files.read_json(path, "the JSON `tddp experiment` writes")
    except OSError as error:  # special files, depth and size: TddpError from read_json
        raise TddpError(
            f"{path}: not readable as the JSON `tddp experiment` writes: {error}"
        ) from None
    if not isinstance(value, dict):
        raise TddpError(f"{path}: malformed (a JSON {type(value).__name__}, not an object)")
    return value


def conditions_of(experiment, results) -> list[str]:
    present = {r["condition"] for r in results}
    return [c["name"] for c in experiment["conditions"] if c["name"] in present]
