"""Modules stay small, or say why not: the size rule of docs/architecture.md.

A module of tddp or of the pouring plugin longer than `LIMIT` lines states its size and
the reason in its docstring, in a paragraph that begins ``Size:`` and gives the length
as "about N lines". Every such statement is kept honest: N is within `TOLERANCE` of the
module's real length, whatever that length is.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PACKAGES = [ROOT / "tddp", ROOT / "tasks/pouring/tddp_pouring"]
LIMIT = 400
TOLERANCE = 0.10  # of the real length
STATED = re.compile(r"about\s+(\d+)\s+lines")


def size_statement(source: str) -> str | None:
    """The ``Size:`` paragraph of a module's docstring, joined into one line, or None."""
    docstring = ast.get_docstring(ast.parse(source)) or ""
    paragraph: list[str] = []
    for line in docstring.splitlines():
        text = line.strip()
        if paragraph and not text:
            break
        if paragraph or text.startswith("Size:"):
            paragraph.append(text)
    return " ".join(paragraph) or None


def size_problem(source: str) -> str | None:
    """What is wrong with a module's length or its stated size; None when nothing is."""
    lines = len(source.splitlines())
    statement = size_statement(source)
    if statement is None:
        if lines > LIMIT:
            return (
                f"{lines} lines, over {LIMIT}, and its docstring states no reason "
                "(a paragraph beginning 'Size: about N lines' and why)"
            )
        return None
    found = STATED.search(statement)
    if found is None:
        return f"its 'Size:' paragraph gives no length ('about N lines'): {statement!r}"
    stated = int(found.group(1))
    if abs(stated - lines) > TOLERANCE * lines:
        return f"its docstring says about {stated} lines; it has {lines}"
    reason = STATED.sub("", statement.removeprefix("Size:"))
    if len(re.findall(r"[A-Za-z]{3,}", reason)) < 3:
        return f"its 'Size:' paragraph gives a length but no reason: {statement!r}"
    return None


def modules() -> list[Path]:
    return sorted(path for package in PACKAGES for path in package.rglob("*.py"))


def test_every_module_is_small_or_states_why():
    problems = []
    for path in modules():
        problem = size_problem(path.read_text(encoding="utf-8"))
        if problem is not None:
            problems.append(f"{path.relative_to(ROOT)}: {problem}")
    assert not problems, "\n".join(problems)


def test_the_packages_are_found():
    names = {path.relative_to(ROOT).as_posix() for path in modules()}
    assert "tddp/core/graph.py" in names
    assert "tasks/pouring/tddp_pouring/state_machine.py" in names


def _module(docstring: str, lines: int) -> str:
    head = f'"""{docstring}"""\n'
    return head + "x = 1\n" * (lines - len(head.splitlines()))


@pytest.mark.parametrize(
    ("docstring", "lines", "problem"),
    [
        ("A short module.", 120, None),
        ("A long module.", 401, "over 400"),
        ("A long module.\n\nIt is long because the options are many.\n", 450, "over 400"),
        ("A module.\n\nSize: about 450 lines, the option table of every model.\n", 450, None),
        ("A module.\n\nSize: about 460 lines, the option\ntable of every model.\n", 430, None),
        ("A module.\n\nSize: about 470 lines, the option table of every model.\n", 300, "says"),
        ("A module.\n\nSize: long, the option table of every model.\n", 450, "no length"),
        ("A module.\n\nSize: about 450 lines.\n", 450, "no reason"),
        ("A module.\n\nThe size: about 450 lines, many options.\n", 450, "over 400"),
    ],
)
def test_size_problem(docstring, lines, problem):
    source = _module(docstring, lines)
    assert len(source.splitlines()) == lines
    found = size_problem(source)
    if problem is None:
        assert found is None
    else:
        assert found is not None and problem in found
