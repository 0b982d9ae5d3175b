"""A condition's overrides deep-merged into a task, remembering where each field came from.

Mappings merge key by key; a plugin block naming another plugin replaces the block;
anything else (lists, numbers, strings, null) replaces the value. `MergedLines` points
an error in a field that a condition set at the experiment file, and elsewhere at the
task file.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from tddp.core.loader import LineMap, Location


class MergedLines(LineMap):
    """Lines of a merged task: fields a condition set point into the experiment file."""

    def __init__(self, task_lines: LineMap, experiment_lines: LineMap):
        super().__init__(task_lines.source, task_lines.lines)
        self.task_lines = task_lines
        self.experiment_lines = experiment_lines
        self.origins: dict[Location, Location] = {}  # task location -> experiment location

    def _origin(self, loc: Location) -> tuple[Location, Location] | None:
        loc = tuple(loc)
        for cut in range(len(loc), 0, -1):
            if loc[:cut] in self.origins:
                return loc[:cut], self.origins[loc[:cut]]
        # A check of a whole mapping (a stage's state) where a condition set one entry.
        for task_loc, origin in self.origins.items() if loc else ():
            extra = len(task_loc) - len(loc)
            if extra > 0 and task_loc[: len(loc)] == loc and len(origin) > extra:
                return loc, origin[:-extra]
        return None

    def line(self, loc: Location) -> int | None:
        match = self._origin(loc)
        if match is None:
            return self.task_lines.line(loc)
        prefix, origin = match
        return self.experiment_lines.line(origin + tuple(loc)[len(prefix) :])

    def message(self, loc: Location, text: str) -> str:
        match = self._origin(loc)
        if match is None:
            return self.task_lines.message(loc, text)
        prefix, origin = match
        return self.experiment_lines.message(origin + tuple(loc)[len(prefix) :], text)


def merge(base: Any, override: Any, task_loc: Location, origin: Location, origins: dict) -> Any:
    """``override`` deep-merged into ``base`` (neither is changed); records what came from where."""
    if isinstance(base, Mapping) and isinstance(override, Mapping):
        replaced = "plugin" in override and override.get("plugin") != base.get("plugin")
        if not replaced:
            out = dict(base)
            for key, value in override.items():
                out[key] = merge(base.get(key), value, task_loc + (key,), origin + (key,), origins)
            return out
    origins[task_loc] = origin
    return copy.deepcopy(override)


def apply_condition(
    merged, condition, where, task_file, lines, origins, problems
) -> dict[str, Any]:
    """``condition``'s overrides merged into the task data ``merged``."""
    for key in ("planner", "evaluation", "environment"):
        block = getattr(condition, key)
        if block is not None:
            merged[key] = merge(merged.get(key), block, (key,), where + (key,), origins)
    for plugin, options in (condition.models or {}).items():
        used = False
        for index, process in enumerate(merged.get("processes") or []):
            model = process.get("model") if isinstance(process, Mapping) else None
            if isinstance(model, Mapping) and model.get("plugin") == plugin:
                used = True
                process = dict(process)
                process["model"] = merge(
                    model,
                    options,
                    ("processes", index, "model"),
                    where + ("models", plugin),
                    origins,
                )
                merged["processes"][index] = process
        if not used:
            problems.append(
                lines.message(
                    where + ("models", plugin),
                    f"no process of {task_file} uses a {plugin!r} model",
                )
            )
    if condition.override:
        merged = merge(merged, condition.override, (), where + ("override",), origins)
    return merged
