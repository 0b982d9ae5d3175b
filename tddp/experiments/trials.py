"""What runs in an experiment's workers: a model set's random-action database, a trial.

Each writes its result atomically (``<database>.json``, the trial's ``result.json``) when it
is complete, so that a run killed midway is resumed, never half-trusted.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import math
import os
import platform
import re
import socket
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tddp.core import registry, reproducible
from tddp.core.database import Database
from tddp.core.errors import TddpError
from tddp.core.files import atomic_open
from tddp.core.learning import learn, open_database, warm_start
from tddp.core.protocols import ReferenceTrainer, StatefulPlanner
from tddp.core.runner import run_episodes
from tddp.core.task import load_task
from tddp.experiments.items import ModelSetItem, TrialItem

RESULT = "result.json"
VERSIONED = (
    "tddp",
    "numpy",
    "scipy",
    "pydantic",
    "networkx",
    "cma",
    "numba",
    "llvmlite",
    "jax",
    "jaxlib",
    "dask",
    "distributed",
    "ray",
)
"""The distributions whose versions every result records (tddp's own and its extras');
the task's plugins add theirs (`plugin_distributions`)."""


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically: a reader sees the old file or the whole new one."""
    with atomic_open(path) as handle:
        json.dump(data, handle, indent=1, default=_jsonable)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return repr(value)


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def versions(task: Mapping[str, Any] | None = None) -> dict[str, str]:
    """Python's version and those of `VERSIONED`, and of the distributions that provide
    ``task``'s plugins (with their own requirements, e.g. a simulator)."""
    out = {"python": platform.python_version()}
    names = list(VERSIONED)
    if task is not None:
        names += [n for n in plugin_distributions(task) if n not in names]
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def plugin_distributions(task: Mapping[str, Any]) -> list[str]:
    """The distributions that provide the plugins a task (as a dict) names, then their
    requirements (not optional extras), in order; tddp's own plugins add nothing new.

    A plugin is found by its name in every kind; one defined in a file of its own
    (``--plugins FILE.py``) belongs to no distribution and adds nothing.
    """
    names = set(_plugin_names(task))
    modules = {e.module for e in registry.entries() if e.name in names}
    provided = importlib.metadata.packages_distributions()
    out: list[str] = []
    for module in sorted(modules):
        for dist in provided.get(module.partition(".")[0], []):
            if dist not in out:
                out.append(dist)
    for dist in [d for d in out if d != "tddp"]:  # tddp's own are in VERSIONED
        for requirement in importlib.metadata.requires(dist) or []:
            if "extra ==" in requirement:
                continue
            name = re.split(r"[\s<>=!~;\[(]", requirement, maxsplit=1)[0]
            if name and name not in out:
                out.append(name)
    return out


def _plugin_names(value: Any) -> Iterator[str]:
    if isinstance(value, Mapping):
        if isinstance(value.get("plugin"), str):
            yield value["plugin"]
        for inner in value.values():
            yield from _plugin_names(inner)
    elif isinstance(value, list | tuple):
        for inner in value:
            yield from _plugin_names(inner)


def episode_records(database: Database) -> list[dict[str, Any]]:
    """Every finished episode of a database: index, status, reward, plan and wall seconds."""
    out = []
    for row in database.episodes():
        if row.status == "running":
            continue
        plans = database.plans(row.id)
        out.append(
            {
                "index": row.index,
                "status": row.status,
                "reward": _number(row.total_reward),
                "plan_seconds": float(sum(p.seconds for p in plans)),
                "seconds": None if row.ended is None else float(row.ended - row.started),
                "reason": row.reason,
            }
        )
    return out


def model_set_complete(database: str | Path, episodes: int, seed: int) -> bool:
    """Whether ``database`` is a complete random-action database of ``episodes`` episodes
    from ``seed``: its ``.json`` marker, written after the last episode, says so."""
    marker = Path(database).with_suffix(".json")
    try:
        done = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return False
    return (
        isinstance(done, dict)
        and done.get("seed") == seed
        and isinstance(done.get("episodes"), int)
        and done["episodes"] == episodes
    )


def run_model_set(item: ModelSetItem) -> dict[str, Any]:
    """Learn a random-action database: ``item.episodes`` episodes into ``item.database``.

    An interrupted database resumes from its committed episodes (`tddp.learn`); the
    ``.json`` marker is written, atomically, only when every episode is in.
    """
    registry.load_modules(item.plugins)
    path = Path(item.database)
    path.parent.mkdir(parents=True, exist_ok=True)
    task = load_task(item.task)
    planner = task.planner(item.random_planner)
    result = learn(task, item.episodes, path, item.seed, planner=planner, progress=False)
    with Database(path, readonly=True) as database:
        finished = database.done_indices()
    count = len([i for i in finished if 0 <= i < item.episodes])
    if len(finished) > count:
        raise TddpError(
            f"{path}: holds {len(finished)} episodes, more than the {item.episodes} of model "
            f"set {item.name!r}; write the results to another folder (--out) or delete it"
        )
    if count < item.episodes:
        raise TddpError(
            f"{path}: {count} of {item.episodes} random-action episodes finished; "
            "the database is not complete (see its failed episodes)"
        )
    done = {"episodes": count, "seed": item.seed, "ran": len(result.episodes)}
    write_json(path.with_suffix(".json"), done)
    return done


def run_work(item: ModelSetItem | TrialItem) -> dict[str, Any]:
    """A model set's database or a trial, whichever ``item`` is (the experiment's one
    function for `Executor.map_after`)."""
    if isinstance(item, ModelSetItem):
        return run_model_set(item)
    return run_trial(item)


def run_trial(item: TrialItem) -> dict[str, Any]:
    """One trial (in a worker): learn or plan its episodes, then write its result.json."""
    began = time.perf_counter()
    registry.load_modules(item.plugins)
    directory = Path(item.directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "db.sqlite"
    result: dict[str, Any] = {
        "experiment": item.experiment,
        "condition": item.condition,
        "trial": item.trial,
        "kind": item.kind,
        "seed": item.seed,
        "key": item.key,
        "configuration": {
            "task": item.task,
            "task_file": item.task_file,
            "online": item.online,
            "offline": None if item.offline is None else item.offline.public(),
            # What the trial imported first, so that `tddp plot` can rebuild its task.
            "plugins": list(item.plugins),
        },
        "database": "db.sqlite",
    }
    if item.kind == "online":
        task = load_task(item.task)
        learn(task, item.online["episodes"], path, item.seed, progress=False)
        with Database(path, readonly=True) as database:
            result["episodes"] = episode_records(database)
    else:
        result["model_sets"] = _offline_trial(item, path)
    result.update(
        versions=versions(item.task),
        platform=reproducible.describe(),
        git=item.git,
        host=socket.gethostname(),
        seconds=time.perf_counter() - began,
        finished=time.time(),
    )
    write_json(directory / RESULT, result)
    return result


def _offline_trial(item: TrialItem, path: Path) -> dict[str, Any]:
    offline = item.offline
    tests = offline.test_episodes
    out = {}
    for position, model_set in enumerate(offline.model_sets):
        if not model_set_complete(model_set.database, model_set.episodes, model_set.seed):
            raise TddpError(
                f"{model_set.database}: the random-action database of model set "
                f"{model_set.name!r} is not complete; it is learned before the trials that "
                "use it (run the experiment, not the trial alone)"
            )
        task = load_task(item.task)  # fresh models for every set
        with Database(model_set.database, readonly=True) as models:
            samples = warm_start(task, models)
            planner = task.planner()
            training = _train_references(item, planner, task, models, position)
            record = open_database(task, path)
            try:
                done = record.done_indices()
                todo = [t for t in range(tests) if position * tests + t not in done]
                if len(todo) < tests:  # resumed: the planner as after the last test episode
                    carried = record.latest_state("planner")  # the sets run in order
                    if carried is not None and isinstance(planner, StatefulPlanner):
                        planner.restore(carried)
                run_episodes(
                    task,
                    todo,
                    item.seed,
                    record,
                    planner=planner,
                    models=models,
                    stored_index=lambda test, position=position: position * tests + test,
                    update=False,
                )
                episodes = [e for e in episode_records(record) if e["index"] // tests == position]
            finally:
                record.close()
        directory = Path(item.directory).parents[2]
        out[model_set.name] = {
            "samples": samples,
            "random_episodes": model_set.episodes,
            "database": os.path.relpath(model_set.database, directory),
            "episodes": episodes,
        }
        if training is not None:
            out[model_set.name]["reference_training"] = training
    return out


def _train_references(item: TrialItem, planner, task, models: Database, position: int):
    """Train the planner's references on the model set (when asked and it has them);
    the report as data, or None. The replay's random stream is the trial's and the set's.

    The trained references are a function of the task's models, the planner's training
    options, the database and the stream, which conditions differing only in how they
    plan share (Grad/Full, Light, Single, NoDBInit of Fig. 7). The first of them to train
    writes the points and the report next to the model database (`_shared_training`);
    the others restore them instead of replaying the episodes again.
    """
    offline = item.offline
    if not offline.train_references or not isinstance(planner, ReferenceTrainer):
        return None
    path = _shared_training(item, planner, models, position)
    if path is not None:
        stored = _stored_training(path, planner)
        if stored is not None:
            return stored
    rng = np.random.default_rng(np.random.SeedSequence(item.seed, spawn_key=(2, position)))
    report = planner.train_references(
        task, models, rng, offline.reference_passes, offline.reference_tolerance
    )
    if report is None:
        return None
    if path is not None:
        state = planner.state()
        write_json(path, {"report": report.as_dict(), "state": state, "shapes": _shapes(state)})
    return report.as_dict()


def _shared_training(item: TrialItem, planner, models: Database, position: int) -> Path | None:
    """Where the references trained for this trial, model set and training are kept, or
    None when they are not shared: a planner that does not name its training options, or a
    checkout whose revision is unknown or has uncommitted changes (the code may differ
    from one trial to the next)."""
    options = planner.training_options()
    if options is None or not isinstance(planner, StatefulPlanner):
        return None
    if item.git is None or item.git.endswith("+dirty"):
        return None
    offline = item.offline
    definition = {
        "task": {k: v for k, v in item.task.items() if k != "planner"},
        "planner": {"plugin": item.task.get("planner", {}).get("plugin"), **options},
        "plugins": list(item.plugins),
        "database": os.path.basename(str(models.path)),
        "seed": item.seed,
        "position": position,
        "rounds": offline.reference_passes,
        "tolerance": offline.reference_tolerance,
        "git": item.git,
        "versions": versions(item.task),
    }
    text = json.dumps(definition, sort_keys=True, default=_jsonable)
    key = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    database = Path(models.path)
    return database.with_name(f"{database.stem}.references-{key}.json")


def _shapes(state) -> dict[str, list[int]]:
    return {name: list(np.shape(value)) for name, value in state.items()}


def _stored_training(path: Path, planner) -> dict[str, Any] | None:
    """The report of references trained before and kept at ``path``, restored into
    ``planner``; None (train them) when the file is missing or not whole."""
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
        state = {
            name: np.array(value, dtype=float).reshape(stored["shapes"][name])
            for name, value in stored["state"].items()
        }
        report = stored["report"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if not isinstance(report, dict):
        return None
    planner.restore(state)
    restored = planner.state()
    if set(restored) != set(state) or not all(np.array_equal(restored[k], state[k]) for k in state):
        return None  # not this planner's references: trained afresh (restore replaces them)
    return report
