"""Calls into plugins that turn a plugin's exception into a `PluginFault` naming it.

The core calls plugin code in a few places (a model's ``predict``, a reward's value, a
planner's ``plan``, an environment's ``reset`` and ``step``). Whatever such a call raises
— or a ``TypeError``/``ValueError`` from using what it returned — becomes one
[`PluginFault`][tddp.PluginFault] with the plugin's kind, name and stage, so
that the episode runner records a failed episode instead of ending the run with a
traceback, and ``tddp plan`` prints one line.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from tddp.core.errors import DatabaseError, EpisodeFailure, PluginFault

# Errors of the database are not the plugin's and end the run as before; an
# EpisodeFailure (a PluginFault included) already says what failed.
_PASSED = (DatabaseError, EpisodeFailure, MemoryError)


def plugin_name(plugin: object) -> str:
    """The registered name of a plugin instance (its class name when it has none)."""
    return str(getattr(type(plugin), "plugin_name", "") or type(plugin).__name__)


@contextlib.contextmanager
def blamed(kind: str, plugin: object, where: str) -> Iterator[None]:
    """Turn any exception raised inside into a `PluginFault` of ``plugin`` at ``where``."""
    try:
        yield
    except _PASSED:
        raise
    except Exception as error:
        message = str(error).strip().splitlines()
        text = message[0][:500] if message else ""
        raise PluginFault(
            kind, plugin_name(plugin), where, f"{type(error).__name__}: {text}".rstrip(": ")
        ) from error
