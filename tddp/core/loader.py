"""Reading task files: ``yaml.safe_load`` semantics, with the line of every field kept.

Errors are collected, not raised one at a time, and each names the file, the line and
the dotted field, and says what was expected::

    task.yaml:14: stages.end.reward.weight.r: Input should be a valid number
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pydantic
import yaml

from tddp.core.errors import ValidationError

Location = tuple[Any, ...]


def dotted(loc: Location) -> str:
    """``("stages", "end", "reward")`` -> ``stages.end.reward``; ints become ``[i]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


class LineMap:
    """Maps field locations to the line (1-based) where they stand in the source text."""

    def __init__(self, source: str | None = None, lines: dict[Location, int] | None = None):
        self.source = source
        self.lines = lines or {}

    def line(self, loc: Location) -> int | None:
        loc = tuple(loc)
        while loc:
            if loc in self.lines:
                return self.lines[loc]
            loc = loc[:-1]
        return self.lines.get((), None)

    def message(self, loc: Location, text: str) -> str:
        where = self.source or "<task>"
        line = self.line(loc)
        if line is not None:
            where = f"{where}:{line}"
        return f"{where}: {dotted(loc)}: {text}"


def _walk(
    node: yaml.Node, loc: Location, lines: dict[Location, int], problems: list[str], source: str
) -> None:
    lines.setdefault(loc, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else str(key_node)
            line = key_node.start_mark.line + 1
            if key in seen and key != "<<":
                problems.append(
                    f"{source}:{line}: {dotted(loc + (key,))}: duplicate key "
                    f"(first given on line {seen[key]}); each name may appear once"
                )
            seen.setdefault(key, line)
            lines[loc + (key,)] = line
            _walk(value_node, loc + (key,), lines, problems, source)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            lines[loc + (index,)] = item.start_mark.line + 1
            _walk(item, loc + (index,), lines, problems, source)


def read_yaml(path: str | Path) -> tuple[Any, LineMap]:
    """Parse a YAML file safely; returns the data and its line map.

    Raises :class:`ValidationError` for a missing, binary, empty or malformed file.
    """
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ValidationError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise ValidationError(f"{source}: is a directory, expected a YAML task file") from None
    except OSError as error:
        raise ValidationError(f"{source}: cannot be read: {error.strerror}") from None
    if b"\x00" in raw:
        raise ValidationError(f"{source}: is a binary file, expected YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValidationError(
            f"{source}: is not UTF-8 text (byte {error.start}); expected a YAML task file"
        ) from None
    return parse_yaml(text, source)


def parse_yaml(text: str, source: str = "<string>") -> tuple[Any, LineMap]:
    """Parse YAML text with the safe loader; see :func:`read_yaml`."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise ValidationError(
                f"{source}: the file is empty; expected a mapping with at least 'name' and 'stages'"
            )
        lines: dict[Location, int] = {}
        problems: list[str] = []
        _walk(node, (), lines, problems, source)
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        what = error.problem or error.context or "malformed YAML"
        raise ValidationError(f"{source}{line}: YAML syntax error: {what}") from None
    except yaml.YAMLError as error:
        raise ValidationError(f"{source}: YAML error: {error}") from None
    finally:
        loader.dispose()
    if problems:
        raise ValidationError(problems, source)
    return data, LineMap(source, lines)


def pydantic_problems(
    error: pydantic.ValidationError, lines: LineMap, prefix: Location = ()
) -> list[str]:
    """One located message per pydantic error."""
    out = []
    for item in error.errors(include_url=False):
        loc = prefix + tuple(part for part in item["loc"] if not _is_union_tag(part))
        text = item["msg"]
        if item["type"] == "extra_forbidden":
            text = "unknown key (not a field here; check its spelling and indentation)"
        elif item["type"] == "missing":
            text = "required field is missing"
        out.append(lines.message(loc, text))
    return out


def _is_union_tag(part: Any) -> bool:
    # pydantic puts the tried union member into the location ("tuple[float, float]").
    return isinstance(part, str) and ("[" in part or part in {"function-after", "none"})


def require_mapping(data: Any, lines: LineMap) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        kind = type(data).__name__ if data is not None else "nothing"
        if isinstance(data, list):
            kind = "a list"
        raise ValidationError(
            lines.message(
                (),
                f"expected a mapping with keys like 'name', 'stages' and "
                f"'processes' at the top level, got {kind}",
            )
        )
    return data
