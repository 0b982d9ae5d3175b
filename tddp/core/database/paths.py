"""What a database path may be, checked before SQLite touches it, and the files beside it.

SQLite opens whatever it is given and writes a ``-journal`` next to it: a device, a named
pipe or a process's own standard output would be written to, and ``/dev/null`` would get
a ``/dev/null-journal``. So the path is checked first: it must be a regular file or a new
path, and not one of this process's standard streams (``/dev/stdout`` redirected to a
file is a regular file too). An existing file must start with SQLite's header, and a file
to be written must be a whole number of its pages (a truncated or extended file passes
SQLite's own quick checks).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from tddp.core.database.schema import SQLITE_HEADER
from tddp.core.errors import DatabaseError

#: The files SQLite keeps beside a database (write-ahead log, its index, rollback journal).
SIDECARS = ("-wal", "-shm", "-journal")
_KINDS = {
    stat.S_ISDIR: "a directory",
    stat.S_ISCHR: "a character device",
    stat.S_ISBLK: "a block device",
    stat.S_ISFIFO: "a named pipe (FIFO)",
    stat.S_ISSOCK: "a socket",
}
_STREAMS = {0: "standard input", 1: "standard output", 2: "standard error"}


def special_kind(mode: int) -> str:
    """What a file of this ``st_mode`` is when it is not a regular file."""
    for test, kind in _KINDS.items():
        if test(mode):
            return kind
    return "not a regular file"


def stream_of(status: os.stat_result) -> str | None:
    """The name of this process's standard stream that is this file, or None."""
    for fd, name in _STREAMS.items():
        try:
            if os.path.samestat(status, os.fstat(fd)):
                return name
        except OSError:  # a closed stream
            continue
    return None


def inspect(path: Path, readonly: bool) -> bool:
    """Refuse a path SQLite must not open; return whether the file exists.

    Checked: the path is not under a file, not a directory, not a special file (device,
    pipe, socket) nor this process's standard stream; an existing non-empty file starts
    with SQLite's header and, when it will be written, holds a whole number of pages.
    """
    try:
        status = path.stat()
    except FileNotFoundError:
        return False
    except NotADirectoryError:
        raise DatabaseError(
            f"cannot open the database {path}: a parent of it is a file, not a directory. "
            "Pass a path inside a directory."
        ) from None
    except OSError as error:
        raise DatabaseError(f"cannot access the database {path}: {error}") from None
    if stat.S_ISDIR(status.st_mode):
        raise DatabaseError(
            f"{path} is a directory, not a database file. Pass a file path such as "
            f"{path / 'episodes.sqlite'}."
        )
    if not stat.S_ISREG(status.st_mode):
        raise DatabaseError(
            f"{path} is {special_kind(status.st_mode)}, not a regular file; a database is "
            "only ever opened on a regular file (SQLite would write a journal beside it). "
            "Pass the path of a database file."
        )
    if (stream := stream_of(status)) is not None:
        raise DatabaseError(
            f"{path} is this process's {stream}; a database cannot share it with the "
            "command's output. Pass the path of a database file."
        )
    if status.st_size > 0:
        _check_header(path, status.st_size, readonly)
    return True


def _check_header(path: Path, size: int, readonly: bool) -> None:
    try:
        with open(path, "rb") as file:
            header = file.read(100)
    except OSError as error:
        raise DatabaseError(f"cannot read the database {path}: {error}") from None
    if header[: len(SQLITE_HEADER)] != SQLITE_HEADER:
        raise DatabaseError(
            f"{path} is not an SQLite database (its first bytes are {header[:16]!r}); "
            "it was left untouched. Move it aside or pass another path."
        )
    if readonly:
        return  # a reader still gets what is readable from a damaged file
    page = int.from_bytes(header[16:18], "big") if len(header) >= 18 else 0
    page = 65536 if page == 1 else page
    if page < 512 or page & (page - 1) or size % page:
        raise DatabaseError(
            f"{path} is damaged: it holds {size} bytes, not a whole number of its "
            f"{page}-byte pages (truncated or extended by something other than SQLite); it "
            "was left untouched and nothing will be added to it. Export what is readable "
            "with `tddp export`, or pass another path."
        )


def same_file(one: Path, other: Path) -> bool:
    """Whether two paths name one file: the same resolved path, or the same inode."""
    try:
        if one.resolve() == other.resolve():
            return True
    except (OSError, RuntimeError):  # a symlink loop
        pass
    try:
        return os.path.samefile(one, other)
    except OSError:  # one of them does not exist
        return False


def check_not_the_database(output: Path, database: Path) -> None:
    """Refuse an output path that is the database or one of the files beside it."""
    for base in dict.fromkeys([database, database.resolve()]):
        for suffix in ("", *SIDECARS):
            part = base.with_name(base.name + suffix)
            if same_file(output, part):
                what = f"the database's {suffix} file" if suffix else "the database itself"
                raise DatabaseError(
                    f"cannot export to {output}: it is {what} ({part}), which the export "
                    "would replace. Pass another output path."
                )
