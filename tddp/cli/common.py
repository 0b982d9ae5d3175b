"""What every command shares: help rendering, output, errors, argument checks.

typer >= 0.2x prints Python annotations (``<bool>``, ``<list[str]>``) in help and shows
arguments as ``{name}``; importing this module replaces both with CLI-style names
(INTEGER, PATH, NAME, [NAME]) for every option and argument of the app.
"""

from __future__ import annotations

import enum
import json
import logging
import math
import re
import sys
import typing
import warnings
from pathlib import Path

import typer
import typer.core
import typer.rich_utils
from rich.console import Console

from tddp.core import registry
from tddp.core.errors import TddpError, ValidationError


def metavar(param) -> str | None:
    """How help shows an option's value: INTEGER, FLOAT, PATH, TEXT or [CHOICE|...].

    Nothing for a flag; an option's own ``metavar`` when it declares one. Shared with the
    generated CLI page (docs/scripts/gen_pages.py), so both read alike.
    """
    if getattr(param, "is_flag", False):
        return None
    if getattr(param, "metavar", None):
        return param.metavar
    annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    for arg in typing.get_args(annotation) or (annotation,):
        if typing.get_origin(arg) is list:
            arg = typing.get_args(arg)[0]
        if isinstance(arg, type) and issubclass(arg, enum.Enum):
            return "[" + "|".join(str(member.value) for member in arg) + "]"
        if arg is not type(None) and isinstance(arg, type):
            return {"int": "INTEGER", "float": "FLOAT", "Path": "PATH"}.get(arg.__name__, "TEXT")
    return "TEXT"


# typer >= 0.2x prints Python annotations (<bool>, <list[str]>) in help; these CLI-style
# names replace them for every option and argument of this app.
# The usage line likewise shows an argument as NAME (required) or [NAME], not {name}.
#
# These replace typer internals, so pyproject.toml pins typer to the minor version they
# were written against, and tests/cli/test_typer_internals.py checks each one is there.
TYPER_INTERNALS = (
    (typer.core.TyperOption, "display_type_rich"),
    (typer.core.TyperArgument, "display_type_rich"),
    (typer.core.TyperArgument, "_usage_display_name"),
    (typer.rich_utils, "_fix_linebreaks"),
)


def _replace(owner, name: str, value) -> None:
    """Set ``owner.name`` to ``value``; an ImportError if typer no longer has ``name``."""
    if not hasattr(owner, name):
        raise ImportError(
            f"tddp's command line needs typer's {getattr(owner, '__name__', owner)}.{name}, "
            f"which typer {typer.__version__} does not have; install the typer version "
            "tddp pins (pip install -e . reinstalls it)"
        )
    setattr(owner, name, value)


for _kind in (typer.core.TyperOption, typer.core.TyperArgument):
    _replace(_kind, "display_type_rich", lambda self, ctx: metavar(self))


def _usage_name(self) -> str:
    name = self.name.upper() if self.required else f"[{self.name.upper()}]"
    return name + ("..." if self.nargs != 1 else "")


_replace(typer.core.TyperArgument, "_usage_display_name", _usage_name)


def _paragraphs(paragraphs: list[str], markup_mode) -> str:
    """A help text's paragraphs after the first, each as one line for rich to wrap.

    typer >= 0.2x keeps a docstring's line breaks there, so a paragraph wrapped at the
    source's width is broken again at the terminal's, mid-sentence. A paragraph that
    starts with ``\b`` keeps its lines (click's mark for preformatted text).
    """
    return "\n\n".join(
        text if text.startswith("\b") else " ".join(text.split()) for text in paragraphs
    )


_replace(typer.rich_utils, "_fix_linebreaks", _paragraphs)


def command_app(**options) -> typer.Typer:
    """A typer app whose help reads as ``tddp``'s: CLI-style value names, no completion.

    ``options`` go to ``typer.Typer`` (e.g. ``help=``); ``no_args_is_help`` is off unless
    given, so that a command with only options runs with none.
    """
    return typer.Typer(**{"add_completion": False, **options})


errors = Console(stderr=True)


def console() -> Console:
    """Rich output on a terminal; when piped, lines as long as their content, never wrapped.

    Made per call so that the check sees the stream of the moment (tests swap it).
    """
    if sys.stdout.isatty():
        return Console()
    return Console(width=100_000, soft_wrap=True, no_color=True)


def plain(doc: str) -> str:
    """A docstring's first line without reST/markdown markup (``x``, [`x`][y], `x`)."""
    first = doc.strip().splitlines()[0] if doc.strip() else ""
    first = re.sub(r"\[`([^`]+)`\]\[[^\]]*\]", r"\1", first)
    return re.sub(r"`+([^`]+)`+", r"\1", first)


MAX_EPISODES = 1_000_000
"""Most episodes ``learn -n`` and ``suite run -n`` take: experiment files' own limit
(`tddp.experiments.schema.MAX_EPISODES`); a count beyond it is a typo, not a run."""

PluginsOption = typer.Option(
    None,
    "--plugins",
    "-p",
    help="A plugin module (file path or dotted name) to import first; may be repeated.",
)


def load_plugins(modules: list[str] | None) -> None:
    registry.load_modules(modules)


def fail(error: Exception) -> None:
    if isinstance(error, OSError):
        # A path that is a directory, a file, missing or not writable: say which and why.
        where = error.filename if error.filename is not None else "?"
        why = error.strerror or str(error)
        if isinstance(error, FileExistsError | NotADirectoryError):
            why += " (a file is where a directory is needed; pass a directory path)"
        elif isinstance(error, IsADirectoryError):
            why += " (a directory is where a file is needed; pass a file path)"
        print(f"error: {where}: {why}", file=sys.stderr)
    elif isinstance(error, ValidationError):
        for problem in error.problems[:20]:
            print(problem, file=sys.stderr)
        if len(error.problems) > 20:
            print(f"... and {len(error.problems) - 20} more problems", file=sys.stderr)
    else:
        print(f"error: {error}", file=sys.stderr)
    raise typer.Exit(1)


def load(path: Path, plugins: list[str] | None):
    from tddp.core.task import load_task

    load_plugins(plugins)
    return load_task(path)


def json_arg(text: str, what: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise TddpError(f"{what} is not valid JSON: {error.msg} at column {error.colno}") from None
    except RecursionError:
        raise TddpError(f"{what} is nested too deeply to be a state") from None
    except ValueError:  # int() refuses more than sys.get_int_max_str_digits() digits
        raise TddpError(
            f"{what} holds an integer of more than {sys.get_int_max_str_digits()} digits, "
            "far beyond any float"
        ) from None


MAX_FLOAT = int(sys.float_info.max)


def state_arg(value, what: str):
    """A state as JSON: ``{dimension: number}`` or ``[number, ...]``, every number finite."""
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = list(enumerate(value))
    else:
        raise TddpError(
            f"{what} must be a JSON object {{dimension: number}} or a list of numbers, "
            f"got {json.dumps(value)[:80]}"
        )
    for key, entry in items:
        if isinstance(entry, bool) or not isinstance(entry, int | float):
            raise TddpError(f"{what}: {key!r} must be a number, got {json.dumps(entry)[:80]}")
        if isinstance(entry, int) and not -MAX_FLOAT <= entry <= MAX_FLOAT:
            raise TddpError(
                f"{what}: {key!r} is an integer of {len(str(abs(entry)))} digits, "
                "beyond the largest float (about 1.8e308)"
            )
        if not math.isfinite(entry):
            raise TddpError(f"{what}: {key!r} must be finite, got {entry}")
    return value


def observed_arg(value) -> dict:
    if not isinstance(value, dict):
        raise TddpError(
            "--observed must be a JSON object {stage: state}, got " + json.dumps(value)[:80]
        )
    return {stage: state_arg(state, f"--observed[{stage!r}]") for stage, state in value.items()}


def episode_rewards(path: Path) -> tuple[list[float], int]:
    from tddp.core.database import Database

    with Database(path, readonly=True) as database:
        rows = database.episodes()
    rewards = [r.total_reward for r in rows if r.status == "done" and r.total_reward is not None]
    return rewards, sum(r.status == "failed" for r in rows)


class _WarningLines(logging.Handler):
    """The library's log records as the command line's own ``warning: ...`` lines.

    Written to the ``sys.stderr`` of the moment, so that output captured per command
    (tests, callers redirecting stderr) gets its own lines.
    """

    def emit(self, record: logging.LogRecord) -> None:
        print(f"{record.levelname.lower()}: {record.getMessage()}", file=sys.stderr)


def warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A Python warning as one ``warning: ...`` line: no file, line number or source line
    (matplotlib's and numpy's warnings are about their input, not about their code)."""
    text = " ".join(str(message).split())
    name = getattr(category, "__name__", "Warning")
    print(f"warning: {text}" + ("" if name == "UserWarning" else f" ({name})"), file=sys.stderr)


def command_logging(ctx: typer.Context) -> None:
    """While a command runs, tddp's log records and Python's warnings are plain
    ``warning: ...`` lines.

    They do not reach the root logger: a dependency that configures it (absl, imported
    by dm_control, does) would print them a second time as ``WARNING:tddp.learn:...``.
    The logger is restored when the command ends.
    """
    logger = logging.getLogger("tddp")
    handler, propagate = _WarningLines(logging.WARNING), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    shown = warnings.showwarning
    warnings.showwarning = warning_line

    def restore() -> None:
        logger.removeHandler(handler)
        logger.propagate = propagate
        warnings.showwarning = shown

    ctx.call_on_close(restore)
