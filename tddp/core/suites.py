"""Suites: named collections of task variants that a plugin ships (as dm_control's suite).

A plugin registers a suite with ``@tddp.suite("name")`` on a function returning
``{variant name: task}`` (a path, a dict or a [`TaskSpec`][tddp.TaskSpec]). ``tddp suite list``
shows them; ``tddp suite run NAME [VARIANT]`` runs a short learning run of each.
Suites from installed plugins are found through the ``tddp.plugins`` entry points.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from tddp.core import registry
from tddp.core.errors import PluginError

SuiteFunction = Callable[[], Mapping[str, Any]]
_suites: dict[str, tuple[SuiteFunction, str]] = {}


def suite(name: str) -> Callable[[SuiteFunction], SuiteFunction]:
    """Decorator: register ``function() -> {variant: task}`` as suite ``name``."""

    def wrap(function: SuiteFunction) -> SuiteFunction:
        if name in _suites and _suites[name][0] is not function:
            raise PluginError(
                f"duplicate suite name {name!r}: already registered from {_suites[name][1]}"
            )
        _suites[name] = (function, registry.origin_of(function))
        return function

    return wrap


def suites() -> dict[str, str]:
    """Every registered suite and where it came from (loads entry points)."""
    registry.load_entry_points()
    return {name: origin for name, (_, origin) in sorted(_suites.items())}


def variants(name: str) -> dict[str, Any]:
    """``{variant: task}`` of suite ``name``; an unknown name lists close matches."""
    if name not in _suites:
        registry.load_entry_points()
    if name not in _suites:
        close = difflib.get_close_matches(name, list(_suites), n=3, cutoff=0.5)
        hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise PluginError(
            f"unknown suite {name!r}{hint} (registered: {', '.join(sorted(_suites)) or 'none'})"
        )
    out = dict(_suites[name][0]())
    for variant, task in out.items():
        if isinstance(task, str | Path) and not Path(task).exists():
            raise PluginError(f"suite {name!r}, variant {variant!r}: {task} does not exist")
    return out
