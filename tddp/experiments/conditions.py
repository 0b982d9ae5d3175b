"""Loading an experiment file: every condition resolved into a checked task.

A condition's overrides are deep-merged into the task (`tddp.experiments.merging`:
mappings merge key by key; a plugin block naming another plugin replaces the block;
anything else replaces the value). An error in a merged task names the experiment file
where the condition set the field, and the task file elsewhere.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pydantic

from tddp.core import registry
from tddp.core.errors import PluginError, TddpError, ValidationError
from tddp.core.loader import (
    LineMap,
    Location,
    dotted,
    pydantic_problems,
    read_yaml,
    require_mapping,
)
from tddp.core.schema import TaskSpec
from tddp.core.task import Task, located_task
from tddp.experiments.merging import MergedLines, apply_condition, merge
from tddp.experiments.schema import Block, Condition, ExperimentSpec, folder_name


@dataclass
class ResolvedCondition:
    """A condition with its merged task (plain data, what a worker loads) and its folder."""

    name: str
    folder: str
    task: dict[str, Any]
    task_file: str
    checked: Task | None = field(default=None, repr=False)

    @property
    def model_key(self) -> str:
        """Which random-action databases this condition can share: same environment, stages."""
        stages = {
            name: [
                sorted((block or {}).get("state") or {}),
                sorted((block or {}).get("action") or {}),
            ]
            for name, block in (self.task.get("stages") or {}).items()
        }
        canonical = json.dumps(
            {"environment": self.task.get("environment"), "stages": stages},
            sort_keys=True,
            default=repr,
        )
        return hashlib.sha256(canonical.encode()).hexdigest()[:10]


@dataclass
class Experiment:
    """A loaded experiment file: its spec, its source text and the resolved conditions."""

    spec: ExperimentSpec
    path: Path
    text: str
    conditions: list[ResolvedCondition]
    lines: LineMap

    @property
    def name(self) -> str:
        return self.spec.name

    def condition(self, name: str) -> ResolvedCondition:
        for condition in self.conditions:
            if condition.name == name:
                return condition
        raise TddpError(
            f"no condition {name!r} in {self.path}; it has "
            + ", ".join(repr(c.name) for c in self.conditions)
        )


def _resolve(
    spec: ExperimentSpec,
    name: str,
    condition: Condition,
    folder: Path,
    lines: LineMap,
    tasks: dict[str, tuple[Any, LineMap]],
    problems: list[str],
) -> ResolvedCondition | None:
    where = ("conditions", name)
    task_file = spec.task if condition.task is None else condition.task
    task_loc = ("task",) if condition.task is None else where + ("task",)
    try:
        path = (folder / task_file).resolve()
        found = path.is_file()
    except (OSError, ValueError) as error:  # a name too long, a loop of links
        problems.append(lines.message(task_loc, f"not a usable task file name: {error}"))
        return None
    if str(path) not in tasks:
        if not found:
            problems.append(lines.message(task_loc, f"no such task file: {path}"))
            return None
        try:
            data, task_lines = read_yaml(path)
            data = require_mapping(data, task_lines)
        except ValidationError as error:
            problems.extend(error.problems)
            return None
        tasks[str(path)] = (data, task_lines)
    data, task_lines = tasks[str(path)]
    merged_lines = MergedLines(task_lines, lines)
    origins = merged_lines.origins
    merged: dict[str, Any] = copy.deepcopy(dict(data))
    if spec.defaults is not None:
        merged = apply_condition(
            merged, spec.defaults, ("defaults",), task_file, lines, origins, problems
        )
    merged = apply_condition(merged, condition, where, task_file, lines, origins, problems)
    try:
        task_spec = TaskSpec.model_validate(merged)
        checked = located_task(task_spec, merged_lines, str(path))
    except pydantic.ValidationError as error:
        problems.extend(pydantic_problems(error, merged_lines))
        return None
    except ValidationError as error:
        problems.extend(error.problems)
        return None
    if task_spec.environment is not None and not _environment_builds(
        checked, merged_lines, problems
    ):
        return None
    return ResolvedCondition(name, folder_name(name), merged, str(path), checked)


def _environment_builds(task: Task, lines: LineMap, problems: list[str]) -> bool:
    """Build and close the condition's environment, as `tddp validate` does: what its
    constructor refuses (stages it does not know, `initial` for a produced stage...)
    is found before any trial starts."""
    try:
        task.environment().close()
    except (ValueError, TypeError, TddpError) as error:
        plugin = task.spec.environment["plugin"]
        problems.append(lines.message(("environment",), f"environment {plugin!r}: {error}"))
        return False
    return True


def _check_kind(spec: ExperimentSpec, lines: LineMap, problems: list[str]) -> None:
    wanted, other = ("online", "offline") if spec.kind == "online" else ("offline", "online")
    if getattr(spec, wanted) is None:
        problems.append(lines.message(("kind",), f"kind {spec.kind} needs an `{wanted}` block"))
    if getattr(spec, other) is not None:
        problems.append(
            lines.message((other,), f"kind {spec.kind} takes no `{other}` block; remove it")
        )


def check_executor(
    block: Mapping[str, Any],
    lines: LineMap,
    loc: Location = ("executor",),
    allow_address: bool = True,
):
    """The executor block's config, or a located [`ValidationError`][tddp.ValidationError].

    With ``allow_address=False`` (an experiment file's own block) an ``address`` is
    refused: executors exchange pickled data with that host, so which host is trusted is
    said on the command line (``--address``) or in code, never by the file.
    """
    if not allow_address and block.get("address") is not None:
        raise ValidationError(
            lines.message(
                loc + ("address",),
                "an experiment file cannot name a cluster address: the executor exchanges "
                "pickled data with that host, so only a host you trust may be named; give "
                "--address on the command line (or load_experiment(..., allow_address=True)); "
                "see 'Trust' in docs/experiments.md",
            )
        )
    try:
        return registry.config_of("executor", block)
    except PluginError as error:
        raise ValidationError(lines.message(loc + ("plugin",), str(error))) from None
    except pydantic.ValidationError as error:
        raise ValidationError(pydantic_problems(error, lines, loc)) from None


def _check_random_planner(block: Block, lines: LineMap, problems: list[str]) -> None:
    loc = ("offline", "random_planner")
    try:
        registry.config_of("planner", block)
    except PluginError as error:
        problems.append(lines.message(loc + ("plugin",), str(error)))
    except pydantic.ValidationError as error:
        problems.extend(pydantic_problems(error, lines, loc))


def load_experiment(path: str | Path, allow_address: bool = False) -> Experiment:
    """A checked `Experiment` from a YAML file.

    ``allow_address``: accept an ``executor.address`` written in the file (trusting the
    file's author with the host it names; see docs/experiments.md, "Trust").

    Raises [`ValidationError`][tddp.ValidationError] whose ``problems`` name file, line and
    field, for the experiment file and for every condition's merged task.
    """
    path = Path(path)
    data, lines = read_yaml(path)
    if not isinstance(data, Mapping):
        raise ValidationError(
            lines.message(
                (),
                "expected a mapping with 'name', 'task', 'kind', 'trials' and "
                f"'conditions' at the top level, got {type(data).__name__}",
            )
        )
    data = dict(data)
    conditions = data.get("conditions")
    if isinstance(conditions, Mapping):  # `Name:` alone means no overrides
        data["conditions"] = {k: ({} if v is None else v) for k, v in conditions.items()}
    try:
        spec = ExperimentSpec.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValidationError(
            pydantic_problems(error, lines, model=ExperimentSpec), str(path)
        ) from None
    problems: list[str] = []
    _check_kind(spec, lines, problems)
    if spec.defaults is not None and spec.defaults.task is not None:
        problems.append(
            lines.message(
                ("defaults", "task"),
                "defaults cannot name a task file; set the experiment's `task` "
                "(or a condition's own `task`)",
            )
        )
    try:
        check_executor(spec.executor, lines, allow_address=allow_address)
    except ValidationError as error:
        problems.extend(error.problems)
    if spec.offline is not None:
        _check_random_planner(spec.offline.random_planner, lines, problems)
    tasks: dict[str, tuple[Any, LineMap]] = {}
    resolved = []
    for name, condition in spec.conditions.items():
        item = _resolve(spec, name, condition or Condition(), path.parent, lines, tasks, problems)
        if item is not None:
            resolved.append(item)
    if spec.plots.surface is not None and not problems:
        _check_surface(spec, resolved, lines, problems)
    if problems:
        raise ValidationError(problems, str(path))
    text = path.read_text(encoding="utf-8")
    return Experiment(spec, path, text, resolved, lines)


def dimension(task: Task, stage: str, name: str) -> tuple[str, int]:
    """``("state" | "action", index)`` of dimension ``name`` of ``stage``.

    ``name`` may be written ``state:NAME`` or ``action:NAME`` where a state and an action
    share a name.
    """
    info = task.graph.check_stage(stage)
    states, actions = list(info.context.state_names), list(info.action_names)
    kind, _, bare = name.partition(":") if ":" in name else ("", "", name)
    if kind not in ("", "state", "action"):
        raise TddpError(f"{name!r}: the prefix must be 'state:' or 'action:'")
    found = []
    if kind in ("", "state") and bare in states:
        found.append(("state", states.index(bare)))
    if kind in ("", "action") and bare in actions:
        found.append(("action", actions.index(bare)))
    if not found:
        raise TddpError(
            f"stage {stage!r} has no dimension {bare!r}; its state is {states}"
            + (f" and its action {actions}" if actions else " and it has no action")
        )
    if len(found) > 1:
        raise TddpError(
            f"{bare!r} is a state and an action of {stage!r}: write state:{bare} or action:{bare}"
        )
    return found[0]


def _check_surface(spec, resolved, lines, problems) -> None:
    surface = spec.plots.surface
    loc = ("plots", "surface")
    names = [c.name for c in resolved]
    for name in surface.conditions or []:
        if name not in names:
            problems.append(lines.message(loc + ("conditions",), f"no condition {name!r}"))
    chosen = [c for c in resolved if surface.conditions is None or c.name in surface.conditions]
    for condition in chosen:
        task = condition.checked
        try:
            task.graph.check_stage(surface.stage)
        except TddpError as error:
            problems.append(lines.message(loc + ("stage",), f"{condition.name}: {error}"))
            return
        picked = []
        for axis in ("x", "y"):
            try:
                picked.append(dimension(task, surface.stage, getattr(surface, axis)))
            except TddpError as error:
                problems.append(lines.message(loc + (axis,), f"{condition.name}: {error}"))
        if len(picked) == 2 and picked[0] == picked[1]:
            problems.append(lines.message(loc + ("y",), "x and y name the same dimension"))
    if surface.trial >= spec.trials:
        problems.append(
            lines.message(loc + ("trial",), f"the experiment has trials 0..{spec.trials - 1}")
        )


__all__ = ["Experiment", "ResolvedCondition", "dimension", "dotted", "load_experiment", "merge"]
