"""Running an experiment: conditions × trials on an executor, resumable, with results.

A trial is (condition, trial index). Its seed comes from the experiment's root seed and the
trial index only (``SeedSequence(seed, spawn_key=(0, trial))``), so every condition meets
the same start states (common random numbers). Trials run in the executor's workers, which
load the resolved task from their item (``tddp.experiments.items``) and build the
environment themselves; a trial's results depend on its seed alone, not on the executor
or the number of workers.

Results folder (docs/experiments.md)::

    DIR/experiment.yaml                      the experiment file, copied
    DIR/experiment.json                      the resolved experiment (what `tddp plot` reads)
    DIR/models/<set>-<key>.sqlite            off-line: random-action databases (+ .json when done)
    DIR/models/<set>-<key>.references-<hash>.json  references trained on it, shared by conditions
    DIR/trials/<condition>/<trial>/db.sqlite the trial's episodes
    DIR/trials/<condition>/<trial>/result.json  written last, atomically: the trial is complete
    DIR/summary.csv                          one row per trial (and model set)
    DIR/comparison.csv                       one row per condition (and model set): mean ± SE,
                                             failure rate with Wilson interval, paired Δ

Running again skips complete trials; an incomplete one resumes from its database.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tddp.core import registry
from tddp.core.errors import TddpError
from tddp.experiments import carry
from tddp.experiments import reuse as reusing
from tddp.experiments.conditions import Experiment, check_executor
from tddp.experiments.items import ModelSetItem, TrialItem, plan_items
from tddp.experiments.revisions import MIXED_FLAG, describe, revision_mix
from tddp.experiments.summary import trial_score, write_summary
from tddp.experiments.trials import RESULT, model_set_complete, run_work, versions, write_json
from tddp.reporting import SCORE_MEANING, TrialProgress, mode_of


def git_revision() -> str | None:
    """The git revision of the tddp checkout (``+dirty`` with uncommitted changes), or None.

    Read without git's optional locks: ``git status`` otherwise takes ``.git/index.lock``
    to refresh the index, and a user's ``git commit`` at that moment fails.
    """
    where = Path(__file__).resolve().parent
    git = ["git", "--no-optional-locks", "-C", str(where)]
    quiet = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}
    try:
        revision = subprocess.run(
            [*git, "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
            env=quiet,
        ).stdout.strip()
        status = subprocess.run(
            [*git, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
            env=quiet,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return revision + ("+dirty" if status else "") if revision else None


# -- the main process --------------------------------------------------------------------
@dataclass
class Report:
    """What `run_experiment` did."""

    directory: Path
    ran: list[tuple[str, int]] = field(default_factory=list)
    skipped: list[tuple[str, int]] = field(default_factory=list)
    #: Of the skipped, those filled from another experiment's identical trial (``reuse``).
    reused: list[tuple[str, int]] = field(default_factory=list)
    failed: list[tuple[str, int, str]] = field(default_factory=list)
    seconds: float = 0.0
    #: Every complete trial's result (run now or before), in no particular order.
    results: list[dict[str, Any]] = field(default_factory=list)
    #: The revisions those trials were run at (`tddp.experiments.revisions`).
    revisions: list[str] = field(default_factory=list)


def _check_revision(
    directory: Path, done: list[dict[str, Any]], current: str | None, allow: bool
) -> None:
    """Refuse to add trials of revision ``current`` (None: none are run) to trials of
    another, or to go on with trials of several, unless ``allow``."""
    mix = revision_mix(done)
    if allow or not mix or (len(mix) == 1 and current in (None, *mix)):
        return
    now = "" if current is None else f"; this checkout is at {current}"
    raise TddpError(
        f"{directory} holds complete trials run at {describe(mix)}{now}. Conditions are "
        "compared at one revision: run at that revision, write to another folder (--out), "
        f"or pass {MIXED_FLAG} to mix them"
    )


def _complete(item: TrialItem) -> dict | None:
    path = Path(item.directory) / RESULT
    if not path.is_file():
        return None
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None  # not ours to trust: the trial is redone
    if result.get("key") != item.key:
        raise TddpError(
            f"{path} was written by another definition of condition {item.condition!r} "
            "(its task, seed or episodes differ); write the results to another folder "
            "(--out) or delete that trial folder"
        )
    return result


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
            {
                "name": c.name,
                "folder": c.folder,
                "task_file": c.task_file,
                "description": describe_condition(experiment, c.name),
            }
            for c in experiment.conditions
        ],
    }


def describe_condition(experiment: Experiment, name: str) -> str:
    """What a condition changes, for a figure's legend: its overrides as ``key = value``
    (``the task as written`` without any) and the comment on its line of the experiment
    file, e.g. ``planner.plugin = ilqr; beyond the paper: Gauss-Newton steps, no noise``."""
    condition = experiment.spec.conditions.get(name)
    changes = []
    if condition is not None:
        data = condition.model_dump(exclude_none=True)
        if "task" in data:
            changes.append(f"task {data.pop('task')}")
        changes += [f"{key} = {value}" for key, value in _flat(data)]
    parts = [", ".join(changes) or "the task as written"]
    line = experiment.lines.line(("conditions", name))
    text = experiment.text.splitlines()
    if line is not None and 1 <= line <= len(text):
        code, hash_mark, comment = text[line - 1].partition(" #")
        if hash_mark and code.count('"') % 2 == 0 and code.count("'") % 2 == 0:
            parts.append(comment.strip())
    return "; ".join(p for p in parts if p)


def _flat(data: Any, prefix: str = "") -> list[tuple[str, str]]:
    """A nested mapping's leaves as ``(dotted.key, value as YAML writes it)``, in order."""
    if isinstance(data, Mapping):
        return [kv for k, v in data.items() for kv in _flat(v, f"{prefix}.{k}" if prefix else k)]
    return [(prefix, _yaml_text(data))]


def _yaml_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_yaml_text(v) for v in value) + "]"
    return str(value)


def schedule(
    model_items: list[ModelSetItem], todo: list[TrialItem]
) -> tuple[list[ModelSetItem | TrialItem], list[list[int]]]:
    """The work of a run in the order it starts, and what each item waits for.

    Shared databases come first; then, trial by trial, the trial's own databases and its
    conditions. A trial item waits for its incomplete databases only, so with two
    workers the next trial's databases are learned while this trial's conditions run,
    and the first results come after one trial's databases, not after all of them.
    Complete databases (`model_set_complete`) are not learned again.
    """
    needed = {m.database for i in todo if i.offline for m in i.offline.model_sets}
    learn = {
        m.database: m
        for m in model_items
        if m.database in needed and not model_set_complete(m.database, m.episodes, m.seed)
    }
    work: list[ModelSetItem | TrialItem] = []
    after: list[list[int]] = []
    position: dict[str, int] = {}

    def add_models(trial: int | None) -> None:
        for database, model in learn.items():
            if model.trial == trial and database not in position:
                position[database] = len(work)
                work.append(model)
                after.append([])

    add_models(None)
    for trial in sorted({i.trial for i in todo}):
        add_models(trial)
        for item in (i for i in todo if i.trial == trial):
            sets = item.offline.model_sets if item.offline else []
            after.append([position[m.database] for m in sets if m.database in position])
            work.append(item)
    return work, after


def run_experiment(
    experiment: Experiment,
    directory: str | Path,
    executor: Mapping[str, Any] | None = None,
    plugins: list[str] | None = None,
    progress: bool | None = None,
    on_result: Callable[[Mapping[str, Any]], None] | None = None,
    collect: str | Path | None = None,
    allow_mixed_revisions: bool = False,
    reuse: list[str | Path] | None = None,
) -> Report:
    """Run every trial not complete in ``directory``; returns what ran, was skipped, failed.

    Args:
        executor: an executor block (default the experiment's own, else ``local``).
        plugins: plugin modules (paths or dotted names) the workers import first.
        progress: ``True`` a rich progress bar, ``False`` nothing, ``None`` the bar on a
            terminal and log lines otherwise.
        collect: a collection folder (`tddp.experiments.carry`): its complete trials
            seed ``directory`` first, and every complete trial is copied into it, each
            as soon as it completes.
        allow_mixed_revisions: run and compare even when the complete trials were run at
            another revision than this checkout's (refused otherwise, naming the mix).
        reuse: results folders of other experiments whose complete on-line trials, run at
            this revision, fill the trials that are the same computation
            (`tddp.experiments.reuse`) instead of running them again.
    """
    began = time.perf_counter()
    directory = Path(directory).resolve()
    block = dict(executor or experiment.spec.executor)
    check_executor(block, experiment.lines)
    plugins = [str(Path(p).resolve()) if Path(p).exists() else p for p in plugins or []]
    revision = git_revision()
    model_items, trial_items = plan_items(experiment, directory, plugins, revision)
    if collect is not None:
        carry.seed(Path(collect), directory, trial_items)
    filled: list[TrialItem] = []
    if reuse:
        pending = [i for i in trial_items if _complete(i) is None]
        filled = reusing.reuse([Path(r) for r in reuse], revision, pending)
    done = _done(trial_items)
    todo = [i for i in trial_items if (i.condition, i.trial) not in done]
    current = revision or f"tddp {versions().get('tddp', '?')}"
    _check_revision(directory, list(done.values()), current if todo else None,
                    allow_mixed_revisions)  # fmt: skip
    _write_experiment(directory, experiment)
    report = Report(directory, skipped=sorted(done))
    report.reused = sorted((i.condition, i.trial) for i in filled)
    results = list(done.values())
    if collect is not None:
        carry.collect(directory, Path(collect), trial_items, experiment.text)
    if todo:
        run = _Run(
            experiment, directory, report, results, allow_mixed_revisions, collect, on_result
        )
        with registry.make("executor", block, None) as pool:
            bar = TrialProgress(
                len(trial_items), len(done), mode_of(progress), trial_score, results
            )
            with bar:
                run.work(pool, bar, model_items, todo)
    write_summary(directory, results, experiment.conditions[0].name, allow_mixed_revisions)
    report.results = results
    report.revisions = list(revision_mix(results))
    report.seconds = time.perf_counter() - began
    return report


def _done(trial_items: list[TrialItem]) -> dict[tuple[str, int], dict]:
    """The complete trials' results, by (condition, trial)."""
    done = {}
    for item in trial_items:
        result = _complete(item)
        if result is not None:
            done[(item.condition, item.trial)] = result
    return done


def _write_experiment(directory: Path, experiment: Experiment) -> None:
    """The results folder, with the experiment file copied and resolved (experiment.json)."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "experiment.yaml").write_text(experiment.text, encoding="utf-8")
    write_json(directory / "experiment.json", _resolved(experiment))


@dataclass
class _Run:
    """The trials of one `run_experiment` call on an executor, and what each outcome does."""

    experiment: Experiment
    directory: Path
    report: Report
    results: list[dict[str, Any]]
    allow_mixed: bool
    collect: str | Path | None
    on_result: Callable[[Mapping[str, Any]], None] | None
    model_errors: dict[int, str] = field(default_factory=dict)

    def work(self, pool, bar: TrialProgress, model_items, todo: list[TrialItem]) -> None:
        """Learn the databases and run the trials in `schedule` order, each outcome as
        it arrives."""
        work, after = schedule(model_items, todo)
        models_todo = [w for w in work if isinstance(w, ModelSetItem)]
        bar.note(f"{SCORE_MEANING[self.experiment.spec.kind]}; each finished trial's line "
                 "shows its score")  # fmt: skip
        if models_todo:
            bar.note(
                f"learning {len(models_todo)} random-action model database(s), "
                "each before the trials that use it"
            )
        for outcome in pool.map_after(run_work, work, after):
            item = work[outcome.index]
            if isinstance(item, ModelSetItem):
                if outcome.error is not None:
                    self.model_errors[outcome.index] = outcome.error
                    bar.note(f"learning {item.database} failed")
            elif outcome.error is not None:
                self.failed(item, self.error_of(outcome, work, after), bar)
            else:
                self.completed(item, outcome.value, bar)

    def error_of(self, outcome, work, after) -> str:
        """A failed trial's error, or the failure of a database it waited for."""
        failed_sets = [j for j in after[outcome.index] if j in self.model_errors]
        if not failed_sets:
            return outcome.error
        first = failed_sets[0]
        return (
            f"not run: learning its random-action database "
            f"{work[first].database} failed:\n{self.model_errors[first]}"
        )

    def failed(self, item: TrialItem, error: str, bar: TrialProgress) -> None:
        """A failed trial: reported, and its error.txt written."""
        where = (item.condition, item.trial)
        self.report.failed.append((*where, error))
        Path(item.directory).mkdir(parents=True, exist_ok=True)
        (Path(item.directory) / "error.txt").write_text(error)
        bar.failed(where, error)

    def completed(self, item: TrialItem, value: dict[str, Any], bar: TrialProgress) -> None:
        """A complete trial: collected, summarised at once, reported."""
        self.report.ran.append((item.condition, item.trial))
        self.results.append(value)
        if self.collect is not None:
            carry.collect_one(value, Path(self.collect), item)
        baseline = self.experiment.conditions[0].name
        write_summary(self.directory, self.results, baseline, self.allow_mixed)
        bar.advance(value)
        if self.on_result is not None:
            self.on_result(value)
