"""docs/architecture.md's "Where things are" names every module of tddp/, and no other.

The table is a tree in a ``text`` block: a line ``  core/`` opens a folder inside the
folder of the line above it with less indentation; the names before a line's
description (``graph.py layout.py``) are files of that folder, ``name/`` entries
folders (a package, whose ``__init__.py`` it stands for). Lines indented past the names
column continue the description above.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
PAGE = ROOT / "docs" / "architecture.md"
#: Indentation from which a line continues the description of the line above it.
CONTINUATION = 16


def _tree_block() -> list[str]:
    text = PAGE.read_text()
    section = text.split("## Where things are", 1)[1]
    match = re.search(r"```text\n(.*?)\n```", section, re.DOTALL)
    assert match, "docs/architecture.md: no ```text block under 'Where things are'"
    return match.group(1).splitlines()


def listed_paths(lines: list[str]) -> set[str]:
    """The files (``tddp/core/graph.py``) and folders (``tddp/core/database/``) the tree names."""
    out: set[str] = set()
    folders: list[tuple[int, str]] = []  # (indent, path) of the open folders
    for line in lines:
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        if indent >= CONTINUATION:
            continue
        names = re.split(r"\s{2,}", line.strip(), maxsplit=1)[0].split()
        while folders and folders[-1][0] >= indent:
            folders.pop()
        parent = folders[-1][1] if folders else ""
        for name in names:
            path = parent + name
            if name.endswith("/"):
                out.add(path)
                # every folder of a nested entry (planners/gd/) is listed with it
                parts = path.rstrip("/").split("/")
                out.update("/".join(parts[:i]) + "/" for i in range(1, len(parts)))
            else:
                out.add(path)
        if len(names) == 1 and names[0].endswith("/"):
            folders.append((indent, parent + names[0]))
    return out


def modules() -> set[str]:
    """Every module of tddp/ as the tree names it: packages as folders."""
    out = set()
    for path in (ROOT / "tddp").rglob("*.py"):
        if "__pycache__" in path.parts:
            continue
        relative = path.relative_to(ROOT).as_posix()
        if path.name == "__init__.py" and path.parent != ROOT / "tddp":
            out.add(relative.removesuffix("__init__.py"))
        else:
            out.add(relative)
    return out


def test_where_things_are_names_every_module():
    listed = listed_paths(_tree_block())
    missing = sorted(modules() - listed)
    assert not missing, (
        f"docs/architecture.md, 'Where things are', does not name {missing}: add each "
        "under its folder"
    )


def test_where_things_are_names_no_module_that_does_not_exist():
    listed = listed_paths(_tree_block())
    stale = sorted(p for p in listed - modules() if not (ROOT / p).exists())
    assert not stale, f"docs/architecture.md, 'Where things are', names {stale}, which do not exist"


def test_the_tree_parser_reads_folders_files_and_continuations():
    lines = [
        "tddp/",
        "  __init__.py            the root",
        "  core/",
        "    graph.py layout.py   the graph; the layout",
        "                         a continuation naming fake.py",
        "    database/            the store",
        "  plugins/",
        "    planners/gd/         the gd planner",
        "    planners/cma.py      cma",
    ]
    assert listed_paths(lines) == {
        "tddp/",
        "tddp/__init__.py",
        "tddp/core/",
        "tddp/core/graph.py",
        "tddp/core/layout.py",
        "tddp/core/database/",
        "tddp/plugins/",
        "tddp/plugins/planners/",
        "tddp/plugins/planners/gd/",
        "tddp/plugins/planners/cma.py",
    }
