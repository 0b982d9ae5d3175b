"""Running an experiment: conditions × trials on an executor, resumable, with results.

A trial is (condition, trial index). Its seed comes from the experiment's root seed and the
trial index only (``SeedSequence(seed, spawn_key=(0, trial))``), so every condition meets
the same start states (common random numbers). Trials run in the executor's workers,
which load the resolved task from plain data and build the environment themselves; a
trial's results depend on its seed alone, not on the executor or the number of workers.

Results folder (docs/experiments.md)::

    DIR/experiment.yaml                      the experiment file, copied
    DIR/experiment.json                      the resolved experiment (what `tddp plot` reads)
    DIR/models/<set>-<key>.sqlite            off-line: random-action databases (+ .json when done)
    DIR/trials/<condition>/<trial>/db.sqlite the trial's episodes
    DIR/trials/<condition>/<trial>/result.json  written last, atomically: the trial is complete
    DIR/summary.csv                          one row per trial (and model set)

Running again skips complete trials; an incomplete one resumes from its database.
"""

from __future__ import annotations

import csv
import hashlib
import importlib.metadata
import json
import math
import os
import platform
import socket
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tddp.core import registry
from tddp.core.database import Database
from tddp.core.errors import TddpError
from tddp.core.files import atomic_open
from tddp.core.learning import learn, open_database, run_episodes, warm_start
from tddp.core.task import load_task
from tddp.experiments.conditions import Experiment, check_executor
from tddp.reporting import RewardSummary, TrialProgress, mode_of

RESULT = "result.json"
VERSIONED = (
    "tddp",
    "numpy",
    "scipy",
    "pydantic",
    "networkx",
    "cma",
    "numba",
    "tddp-pouring",
    "mujoco",
    "dm-control",
    "dask",
    "distributed",
    "ray",
)


# -- seeds -------------------------------------------------------------------------------
def trial_seed(root: int, trial: int) -> int:
    """The seed of trial ``trial``: the same for every condition."""
    sequence = np.random.SeedSequence(root, spawn_key=(0, trial))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def model_seed(root: int, trial: int | None = None) -> int:
    """Seed of the random-action episodes; one for all model sets (the smaller set's
    episodes are then the first episodes of the larger)."""
    key = (1,) if trial is None else (1, trial)
    sequence = np.random.SeedSequence(root, spawn_key=key)
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


# -- small helpers -----------------------------------------------------------------------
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


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def git_revision() -> str | None:
    """The git revision of the tddp checkout (``+dirty`` with uncommitted changes), or None."""
    where = Path(__file__).resolve().parent
    try:
        revision = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return revision + ("+dirty" if status else "") if revision else None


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


# -- what runs in the workers ------------------------------------------------------------
def run_model_set(item: Mapping[str, Any]) -> dict[str, Any]:
    """Learn a random-action database: ``item["episodes"]`` episodes into ``item["database"]``."""
    registry.load_modules(item["plugins"])
    path = Path(item["database"])
    path.parent.mkdir(parents=True, exist_ok=True)
    task = load_task(item["task"])
    planner = task.planner(item["random_planner"])
    result = learn(task, item["episodes"], path, item["seed"], planner=planner, progress=False)
    with Database(path, readonly=True) as database:
        count = len(database.done_indices())
    done = {"episodes": count, "seed": item["seed"], "ran": len(result.episodes)}
    write_json(path.with_suffix(".json"), done)
    return done


def run_trial(item: Mapping[str, Any]) -> dict[str, Any]:
    """One trial (in a worker): learn or plan its episodes, then write its result.json."""
    began = time.perf_counter()
    registry.load_modules(item["plugins"])
    directory = Path(item["directory"])
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "db.sqlite"
    result: dict[str, Any] = {
        "experiment": item["experiment"],
        "condition": item["condition"],
        "trial": item["trial"],
        "kind": item["kind"],
        "seed": item["seed"],
        "key": item["key"],
        "configuration": {
            "task": item["task"],
            "task_file": item["task_file"],
            "online": item["online"],
            "offline": _offline_public(item["offline"]),
        },
        "database": "db.sqlite",
    }
    if item["kind"] == "online":
        task = load_task(item["task"])
        learn(task, item["online"]["episodes"], path, item["seed"], progress=False)
        with Database(path, readonly=True) as database:
            result["episodes"] = episode_records(database)
    else:
        result["model_sets"] = _offline_trial(item, path)
    result.update(
        versions=versions(),
        git=item["git"],
        host=socket.gethostname(),
        seconds=time.perf_counter() - began,
        finished=time.time(),
    )
    write_json(directory / RESULT, result)
    return result


def _offline_public(offline: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if offline is None:
        return None
    return {
        "test_episodes": offline["test_episodes"],
        "random_planner": offline["random_planner"],
        "model_sets": [
            {k: v for k, v in m.items() if k != "database"} for m in offline["model_sets"]
        ],
    }


def _offline_trial(item: Mapping[str, Any], path: Path) -> dict[str, Any]:
    offline = item["offline"]
    tests = offline["test_episodes"]
    out = {}
    for position, model_set in enumerate(offline["model_sets"]):
        if not model_set["shared"]:
            run_model_set(
                {
                    "plugins": item["plugins"],
                    "task": item["task"],
                    "database": model_set["database"],
                    "episodes": model_set["episodes"],
                    "seed": model_set["seed"],
                    "random_planner": offline["random_planner"],
                }
            )
        task = load_task(item["task"])  # fresh models for every set
        with Database(model_set["database"], readonly=True) as models:
            samples = warm_start(task, models)
            record = open_database(task, path)
            try:
                done = record.done_indices()
                todo = [t for t in range(tests) if position * tests + t not in done]
                run_episodes(
                    task,
                    todo,
                    item["seed"],
                    record,
                    models=models,
                    stored_index=lambda test, position=position: position * tests + test,
                    update=False,
                )
                episodes = [e for e in episode_records(record) if e["index"] // tests == position]
            finally:
                record.close()
        directory = Path(item["directory"]).parents[2]
        out[model_set["name"]] = {
            "samples": samples,
            "random_episodes": model_set["episodes"],
            "database": os.path.relpath(model_set["database"], directory),
            "episodes": episodes,
        }
    return out


# -- the main process --------------------------------------------------------------------
@dataclass
class Report:
    """What :func:`run_experiment` did."""

    directory: Path
    ran: list[tuple[str, int]] = field(default_factory=list)
    skipped: list[tuple[str, int]] = field(default_factory=list)
    failed: list[tuple[str, int, str]] = field(default_factory=list)
    seconds: float = 0.0


def _key(data: Mapping[str, Any]) -> str:
    canonical = json.dumps(data, sort_keys=True, default=repr)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def plan_items(
    experiment: Experiment, directory: Path, plugins: list[str], git: str | None
) -> tuple[list[dict], list[dict]]:
    """(model-set items, trial items) of the whole experiment."""
    spec = experiment.spec
    models: dict[str, dict] = {}
    trials = []
    for condition in experiment.conditions:
        for trial in range(spec.trials):
            seed = trial_seed(spec.seed, trial)
            trial_dir = directory / "trials" / condition.folder / str(trial)
            offline = None
            if spec.kind == "offline":
                sets = []
                for name, episodes in spec.offline.model_sets.items():
                    shared = spec.offline.shared_models
                    if shared:
                        stem = f"{_folder(name)}-{condition.model_key}"
                        database = directory / "models" / f"{stem}.sqlite"
                        models.setdefault(
                            str(database),
                            {
                                "plugins": plugins,
                                "task": condition.task,
                                "database": str(database),
                                "episodes": episodes,
                                "seed": model_seed(spec.seed),
                                "random_planner": spec.offline.random_planner,
                                "name": name,
                            },
                        )
                        seed_of_set = model_seed(spec.seed)
                    else:
                        database = trial_dir / "models" / f"{_folder(name)}.sqlite"
                        seed_of_set = model_seed(spec.seed, trial)
                    sets.append(
                        {
                            "name": name,
                            "episodes": episodes,
                            "seed": seed_of_set,
                            "shared": shared,
                            "database": str(database),
                        }
                    )
                offline = {
                    "test_episodes": spec.offline.test_episodes,
                    "random_planner": spec.offline.random_planner,
                    "model_sets": sets,
                }
            online = spec.online.model_dump() if spec.kind == "online" else None
            item = {
                "experiment": spec.name,
                "condition": condition.name,
                "folder": condition.folder,
                "trial": trial,
                "seed": seed,
                "kind": spec.kind,
                "task": condition.task,
                "task_file": condition.task_file,
                "online": online,
                "offline": offline,
            }
            item["key"] = _key({**item, "offline": _offline_public(offline)})
            item.update(directory=str(trial_dir), plugins=plugins, git=git)
            trials.append(item)
    return list(models.values()), trials


def _folder(name: str) -> str:
    from tddp.experiments.schema import folder_name

    return folder_name(name)


def _complete(item: Mapping[str, Any]) -> dict | None:
    path = Path(item["directory"]) / RESULT
    if not path.is_file():
        return None
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None  # not ours to trust: the trial is redone
    if result.get("key") != item["key"]:
        raise TddpError(
            f"{path} was written by another definition of condition {item['condition']!r} "
            "(its task, seed or episodes differ); write the results to another folder "
            "(--out) or delete that trial folder"
        )
    return result


def trial_score(result: Mapping[str, Any]) -> float:
    """One number per trial: the mean reward of its last 10 episodes (on-line) or of its
    test episodes over all model sets (off-line); failed episodes are left out."""
    if result["kind"] == "online":
        return RewardSummary.of(e["reward"] for e in result["episodes"]).last10
    return RewardSummary.of(
        e["reward"] for s in result["model_sets"].values() for e in s["episodes"]
    ).mean


SUMMARY_COLUMNS = (
    "condition",
    "trial",
    "seed",
    "model_set",
    "episodes",
    "failed",
    "mean_reward",
    "min_reward",
    "max_reward",
    "last10_reward",
    "mean_plan_seconds",
    "max_plan_seconds",
    "seconds",
)


def summary_rows(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    groups = (
        {"": result["episodes"]}
        if result["kind"] == "online"
        else {name: s["episodes"] for name, s in result["model_sets"].items()}
    )
    rows = []
    for model_set, episodes in groups.items():
        rewards = RewardSummary.of(e["reward"] for e in episodes)
        plans = [e["plan_seconds"] for e in episodes]
        given = rewards.count > 0
        rows.append(
            {
                "condition": result["condition"],
                "trial": result["trial"],
                "seed": result["seed"],
                "model_set": model_set,
                "episodes": len(episodes),
                "failed": sum(e["status"] == "failed" for e in episodes),
                "mean_reward": rewards.mean if given else "",
                "min_reward": rewards.min if given else "",
                "max_reward": rewards.max if given else "",
                "last10_reward": rewards.last10 if given else "",
                "mean_plan_seconds": np.mean(plans) if plans else "",
                "max_plan_seconds": max(plans) if plans else "",
                "seconds": round(result["seconds"], 3),
            }
        )
    return rows


def write_summary(directory: Path, results: list[Mapping[str, Any]]) -> Path:
    path = directory / "summary.csv"
    order = {}
    with atomic_open(path, newline="") as handle:
        writer = csv.DictWriter(handle, SUMMARY_COLUMNS)
        writer.writeheader()
        for result in sorted(
            results, key=lambda r: (order.setdefault(r["condition"], len(order)), r["trial"])
        ):
            writer.writerows(summary_rows(result))
    return path


def _resolved(experiment: Experiment) -> dict[str, Any]:
    spec = experiment.spec
    return {
        "name": spec.name,
        "description": spec.description,
        "kind": spec.kind,
        "trials": spec.trials,
        "seed": spec.seed,
        "online": None if spec.online is None else spec.online.model_dump(),
        "offline": None if spec.offline is None else spec.offline.model_dump(),
        "plots": spec.plots.model_dump(),
        "source": str(experiment.path),
        "conditions": [
            {"name": c.name, "folder": c.folder, "task_file": c.task_file}
            for c in experiment.conditions
        ],
    }


def run_experiment(
    experiment: Experiment,
    directory: str | Path,
    executor: Mapping[str, Any] | None = None,
    plugins: list[str] | None = None,
    progress: bool | None = None,
    on_result: Callable[[Mapping[str, Any]], None] | None = None,
) -> Report:
    """Run every trial not complete in ``directory``; returns what ran, was skipped, failed.

    Args:
        executor: an executor block (default the experiment's own, else ``local``).
        plugins: plugin modules (paths or dotted names) the workers import first.
        progress: ``True`` a rich progress bar, ``False`` nothing, ``None`` the bar on a
            terminal and log lines otherwise.
    """
    began = time.perf_counter()
    directory = Path(directory).resolve()
    block = dict(executor or experiment.spec.executor)
    check_executor(block, experiment.lines)
    plugins = [str(Path(p).resolve()) if Path(p).exists() else p for p in plugins or []]
    model_items, trial_items = plan_items(experiment, directory, plugins, git_revision())
    done = {}
    for item in trial_items:
        result = _complete(item)
        if result is not None:
            done[(item["condition"], item["trial"])] = result
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "experiment.yaml").write_text(experiment.text, encoding="utf-8")
    write_json(directory / "experiment.json", _resolved(experiment))
    report = Report(directory, skipped=sorted(done))
    todo = [i for i in trial_items if (i["condition"], i["trial"]) not in done]
    results = list(done.values())
    if todo:
        needed = {m["database"] for i in todo if i["offline"] for m in i["offline"]["model_sets"]}
        model_todo = [
            m
            for m in model_items
            if m["database"] in needed and not Path(m["database"]).with_suffix(".json").is_file()
        ]
        with registry.make("executor", block, None) as pool:
            bar = TrialProgress(
                len(trial_items), len(done), mode_of(progress), trial_score, results
            )
            with bar:
                if model_todo:
                    bar.note(f"learning {len(model_todo)} random-action model database(s)")
                    for outcome in pool.map(run_model_set, model_todo):
                        if outcome.error is not None:
                            raise TddpError(
                                f"learning {model_todo[outcome.index]['database']} failed:\n"
                                f"{outcome.error}"
                            )
                for outcome in pool.map(run_trial, todo):
                    item = todo[outcome.index]
                    where = (item["condition"], item["trial"])
                    if outcome.error is not None:
                        report.failed.append((*where, outcome.error))
                        Path(item["directory"]).mkdir(parents=True, exist_ok=True)
                        (Path(item["directory"]) / "error.txt").write_text(outcome.error)
                        bar.failed(where, outcome.error)
                        continue
                    report.ran.append(where)
                    results.append(outcome.value)
                    write_summary(directory, results)
                    bar.advance(outcome.value)
                    if on_result is not None:
                        on_result(outcome.value)
    write_summary(directory, results)
    report.seconds = time.perf_counter() - began
    return report
