"""Atomic file writes, and reads that refuse what is not a regular file.

An atomic write lets a reader see either the old file or the whole new one. The readers
(`read_regular`, `read_json`) refuse a named pipe, a device, a directory or a /proc file
with one `TddpError` line instead of blocking on it or reading without end, and a JSON
file gets the depth limit of task files (`MAX_DEPTH`, which the task-file loader uses
too) and a size limit (`MAX_JSON_BYTES`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from tddp.core.errors import TddpError

MAX_DEPTH = 64
"""Deepest nesting of mappings and lists in a task, experiment or JSON file, counted
after alias expansion (task files) or as parsed (JSON)."""

MAX_JSON_BYTES = 64 * 1024 * 1024
"""Largest JSON file read (64 MiB): a trial's result.json of 300 episodes is about 56 kB."""


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _refusal(path: str | Path, what: str, mode: int) -> TddpError:
    return TddpError(f"{path}: is {_kind(mode)}; {what} must be a regular file")


def require_regular_file(path: str | Path, what: str) -> None:
    """Raise a one-line `TddpError` unless ``path`` is a regular file (or does not exist).

    ``what`` names the file in the message ("the task file", "a trial's result"). A
    missing path is left to the caller (opening it raises ``FileNotFoundError``); a
    symbolic link is judged by what it points to; a /proc file, which is regular but
    has no size, is refused too.
    """
    try:
        info = os.stat(path)
    except FileNotFoundError:
        return
    except ValueError as error:  # an embedded NUL byte
        raise TddpError(f"{str(path)!r}: not a usable file name: {error}") from None
    if not stat.S_ISREG(info.st_mode) or _proc(path):
        raise _refusal(path, what, info.st_mode)


def _proc(path: str | Path) -> bool:
    """A file of /proc or /sys: regular to stat, endless or blocking to read."""
    try:
        real = Path(path).resolve()
    except (OSError, RuntimeError):
        return False
    return real.parts[1:2] in (("proc",), ("sys",))


def read_regular(path: str | Path, what: str, limit: int) -> bytes:
    """Up to ``limit + 1`` bytes of ``path``, refusing anything but a regular file.

    The file is opened without blocking (a named pipe without a writer opens at once)
    and judged by the descriptor, so it cannot be swapped between the check and the
    read. Raises `TddpError` for a special file, ``IsADirectoryError`` for a directory
    and ``OSError`` as ``open`` does.
    """
    if _proc(path):
        raise TddpError(f"{path}: is a file of /proc or /sys; {what} must be a regular file")
    descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    try:
        mode = os.fstat(descriptor).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        if not stat.S_ISREG(mode):
            raise _refusal(path, what, mode)
        os.set_blocking(descriptor, True)
        with os.fdopen(descriptor, "rb", closefd=False) as stream:
            return stream.read(limit + 1)
    finally:
        os.close(descriptor)


def json_depth(value: Any) -> int:
    """How deeply lists and objects nest in a parsed JSON value (0 for a scalar)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            node = list(node.values())
        if isinstance(node, list):
            deepest = max(deepest, depth)
            stack.extend((child, depth + 1) for child in node)
    return deepest


def parse_json(text: str, what: str) -> Any:
    """JSON text parsed under the limits of task files; a one-line `TddpError` if not.

    Refuses text longer than `MAX_JSON_BYTES`, nesting deeper than
    `MAX_DEPTH`, integers beyond Python's digit limit and malformed text.
    """
    if len(text) > MAX_JSON_BYTES:
        raise TddpError(f"{what}: larger than {MAX_JSON_BYTES} bytes")
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise TddpError(
            f"{what}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}"
        ) from None
    except RecursionError:
        raise TddpError(f"{what}: nested more than {MAX_DEPTH} levels deep") from None
    except ValueError:  # int() refuses more than sys.get_int_max_str_digits() digits
        raise TddpError(
            f"{what}: holds an integer of more than {sys.get_int_max_str_digits()} digits"
        ) from None
    if json_depth(value) > MAX_DEPTH:
        raise TddpError(f"{what}: nested more than {MAX_DEPTH} levels deep")
    return value


def read_json(path: str | Path, what: str) -> Any:
    """A JSON file parsed under the limits of `parse_json`, if it is a regular file.

    Raises `TddpError` naming ``path`` for a special file, a file larger than
    `MAX_JSON_BYTES`, text that is not UTF-8 or not JSON, or JSON nested too deeply;
    ``OSError`` as ``open`` does (a missing file, a directory, no permission).
    """
    raw = read_regular(path, what, MAX_JSON_BYTES)
    if len(raw) > MAX_JSON_BYTES:
        raise TddpError(f"{path}: larger than {MAX_JSON_BYTES} bytes; {what} is not that large")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise TddpError(f"{path}: not UTF-8 text (byte {error.start}); {what} is JSON") from None
    return parse_json(text, str(path))


@contextlib.contextmanager
def atomic_open(path: str | Path, newline: str | None = None) -> Iterator[IO[str]]:
    """Open ``path`` for writing text (UTF-8) through a temporary file beside it.

    On a clean exit the temporary is flushed to disk and renamed over ``path`` (an atomic
    replace on POSIX and Windows); on an exception it is removed and ``path`` is left as
    it was. The parent directory must exist. Only a regular file or a new path is
    written: a device (``/dev/null``), a named pipe or a socket would be replaced by a
    regular file, so it is refused with a `TddpError` before anything is written.
    """
    path = Path(path)
    _replaceable(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        with open(temporary, "w", encoding="utf-8", newline=newline) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _replaceable(path)  # it may have changed meanwhile
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _replaceable(path: Path) -> None:
    """Refuse to replace what is not a regular file (a symbolic link: what it points to)."""
    from tddp.core.errors import TddpError

    if path.exists() and not path.is_file():
        what = "a directory" if path.is_dir() else "a device, a named pipe or a socket"
        raise TddpError(
            f"cannot write {path}: it is {what}, not a regular file, and an atomic write "
            "would replace it. Pass the path of a regular file."
        )
