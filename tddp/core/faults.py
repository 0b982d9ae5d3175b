"""Calls into plugins that turn a plugin's exception into a `PluginFault` naming it.

The core calls plugin code in a few places (a model's ``predict``, a reward's value, a
planner's ``plan``, an environment's ``reset`` and ``step``). Whatever such a call raises
— or a ``TypeError``/``ValueError`` from using what it returned — becomes one
[`PluginFault`][tddp.PluginFault] with the plugin's kind, name and stage, so
that the episode runner records a failed episode instead of ending the run with a
traceback, and ``tddp plan`` prints one line.

A ``MemoryError`` is the plugin's too (the batch it asked for did not fit): it fails the
episode like any other fault, and is dropped with its traceback before the fault is
raised, so that the frames holding the batch are freed before the run goes on.
"""

from __future__ import annotations

import contextlib
import traceback
from collections.abc import Iterator

from tddp.core.errors import DatabaseError, EpisodeFailure, PluginFault

# Errors of the database are not the plugin's and end the run as before; an
# EpisodeFailure (a PluginFault included) already says what failed.
_PASSED = (DatabaseError, EpisodeFailure)


def plugin_name(plugin: object) -> str:
    """The registered name of a plugin instance (its class name when it has none)."""
    return str(getattr(type(plugin), "plugin_name", "") or type(plugin).__name__)


@contextlib.contextmanager
def blamed(kind: str, plugin: object, where: str) -> Iterator[None]:
    """Turn any exception raised inside into a `PluginFault` of ``plugin`` at ``where``."""
    out_of_memory = None
    try:
        yield
    except _PASSED:
        raise
    except MemoryError as error:
        out_of_memory = str(error).strip().splitlines()[0][:200] if str(error).strip() else ""
        traceback.clear_frames(error.__traceback__)  # the plugin's frames let go of the batch
    except Exception as error:
        message = str(error).strip().splitlines()
        text = message[0][:500] if message else ""
        raise PluginFault(
            kind, plugin_name(plugin), where, f"{type(error).__name__}: {text}".rstrip(": ")
        ) from error
    if out_of_memory is not None:  # raised outside the handler: the batch's frames are gone
        detail = f" ({out_of_memory})" if out_of_memory else ""
        raise PluginFault(kind, plugin_name(plugin), where, f"MemoryError: out of memory{detail}")
