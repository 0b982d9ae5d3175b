"""Reading task files: ``yaml.safe_load`` semantics, with the line of every field kept.

Errors are collected, not raised one at a time, and each names the file, the line and
the dotted field, and says what was expected::

    task.yaml:14: stages.end.reward.weight.r: Input should be a valid number
"""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pydantic
import yaml

from tddp.core.errors import TddpError, ValidationError
from tddp.core.files import MAX_DEPTH, read_regular

Location = tuple[Any, ...]


def dotted(loc: Location) -> str:
    """``("stages", "end", "reward")`` -> ``stages.end.reward``; ints become ``[i]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + _short(str(part))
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


# Limits on what a task or experiment file may be (docs/task-files.md, "Limits"). Safe
# YAML loaders bound alias expansion the same way: a few hundred bytes of nested aliases
# otherwise expand into gigabytes before any field is checked.
MAX_DOCUMENT_BYTES = 1_048_576
"""Largest file read (1 MiB); task files are a few kilobytes."""
MAX_NODES = 100_000
"""Most values (mappings, lists, scalars) in a document after alias expansion."""
_KEY_CHARS = 80  # longer keys are shortened in messages


def _short(text: str) -> str:
    return text if len(text) <= _KEY_CHARS else text[: _KEY_CHARS - 1] + "…"


class _Loader(yaml.SafeLoader):
    """The safe loader, refusing deep nesting while composing and locating bad scalars."""

    def __init__(self, text: str):
        super().__init__(text)
        self._depth = 0

    def compose_node(self, parent, index):
        # PyYAML composes recursively; refusing at MAX_DEPTH keeps the stack shallow.
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"nested more than {MAX_DEPTH} levels deep",
                    self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError, TypeError, IndexError, KeyError) as error:
            # e.g. an empty `!!int`, `2001-13-01` as a date or an integer of 5000 digits
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read this value: {error}", node.start_mark
            ) from None


class _Walk:
    """Records each field's line; refuses duplicate keys, recursive aliases and bombs."""

    def __init__(self, source: str):
        self.source = source
        self.lines: dict[Location, int] = {}
        self.problems: list[str] = []
        self.nodes = 0

    def fatal(self, node: yaml.Node, loc: Location, text: str) -> ValidationError:
        return ValidationError(f"{self.source}:{node.start_mark.line + 1}: {dotted(loc)}: {text}")

    def run(self, root: yaml.Node) -> None:
        # Iterative, so neither nesting nor a recursive alias can exhaust the stack.
        stack: list[tuple[yaml.Node, Location, frozenset[int]]] = [(root, (), frozenset())]
        while stack:
            node, loc, above = stack.pop()
            self.nodes += 1
            if self.nodes > MAX_NODES:
                raise self.fatal(
                    node,
                    loc,
                    f"the document expands to more than {MAX_NODES} values (through "
                    "aliases, *name); write the values out or use fewer aliases",
                )
            if len(loc) > MAX_DEPTH:
                raise self.fatal(
                    node, loc, f"nested more than {MAX_DEPTH} levels deep (through aliases)"
                )
            self.lines.setdefault(loc, node.start_mark.line + 1)
            if not isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
                continue
            if id(node) in above:
                raise self.fatal(
                    node,
                    loc,
                    "recursive alias: this value contains itself (an alias *name inside "
                    "the value its anchor &name marks)",
                )
            inner = above | {id(node)}
            children: list[tuple[yaml.Node, Location]] = []
            if isinstance(node, yaml.MappingNode):
                seen: dict[str, int] = {}
                for key_node, value_node in node.value:
                    if isinstance(key_node, yaml.ScalarNode):
                        key = key_node.value
                    else:  # a mapping or list as a key; never printed whole (it may be huge)
                        key = f"<{key_node.id} key>"
                    line = key_node.start_mark.line + 1
                    if key in seen and key != "<<":
                        self.problems.append(
                            f"{self.source}:{line}: {dotted(loc + (key,))}: duplicate key "
                            f"(first given on line {seen[key]}); each name may appear once"
                        )
                    seen.setdefault(key, line)
                    self.lines[loc + (key,)] = line
                    children.append((value_node, loc + (key,)))
            else:
                for index, item in enumerate(node.value):
                    self.lines[loc + (index,)] = item.start_mark.line + 1
                    children.append((item, loc + (index,)))
            stack.extend((child, where, inner) for child, where in reversed(children))


def read_yaml(path: str | Path) -> tuple[Any, LineMap]:
    """Parse a YAML file safely; returns the data and its line map.

    Raises :class:`ValidationError` for a missing, binary, empty, oversized or malformed
    file (see :data:`MAX_DOCUMENT_BYTES`, :data:`MAX_DEPTH`, :data:`MAX_NODES`).
    """
    source = str(path)
    try:
        raw = read_regular(path, "a task or experiment file", MAX_DOCUMENT_BYTES)
    except TddpError as error:  # a named pipe, a device, a /proc file
        raise ValidationError(str(error)) from None
    except FileNotFoundError:
        raise ValidationError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise ValidationError(f"{source}: is a directory, expected a YAML task file") from None
    except OSError as error:
        raise ValidationError(f"{source}: cannot be read: {error.strerror}") from None
    except ValueError as error:  # an embedded NUL byte in the path
        raise ValidationError(f"{source!r}: not a usable file name: {error}") from None
    if len(raw) > MAX_DOCUMENT_BYTES:
        raise ValidationError(
            f"{source}: larger than {MAX_DOCUMENT_BYTES} bytes; task and experiment files "
            "are a few kilobytes (see 'Limits' in docs/task-files.md)"
        )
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
    if len(text) > MAX_DOCUMENT_BYTES:
        raise ValidationError(f"{source}: larger than {MAX_DOCUMENT_BYTES} characters")
    loader = None
    try:
        loader = _Loader(text)
        node = loader.get_single_node()
        if node is None:
            raise ValidationError(
                f"{source}: the file is empty; expected a mapping with at least 'name' and 'stages'"
            )
        walk = _Walk(source)
        walk.run(node)
        data = loader.construct_document(node)
    except yaml.reader.ReaderError as error:
        # Raised while the text is first read (control characters such as ESC), unmarked.
        line = text.count("\n", 0, max(error.position, 0)) + 1
        raise ValidationError(
            f"{source}:{line}: YAML syntax error: character #x{error.character:04x} is not "
            "allowed in YAML text (a control character); remove it"
        ) from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        what = error.problem or error.context or "malformed YAML"
        raise ValidationError(f"{source}{line}: YAML syntax error: {what}") from None
    except yaml.YAMLError as error:
        raise ValidationError(f"{source}: YAML error: {error}") from None
    except RecursionError:  # a last guard; MAX_DEPTH normally refuses first
        raise ValidationError(f"{source}: nested too deeply to read") from None
    finally:
        if loader is not None:
            loader.dispose()
    if walk.problems:
        raise ValidationError(walk.problems, source)
    return data, LineMap(source, walk.lines)


def pydantic_problems(
    error: pydantic.ValidationError,
    lines: LineMap,
    prefix: Location = (),
    model: type[pydantic.BaseModel] | None = None,
) -> list[str]:
    """One located message per pydantic error.

    With ``model`` (the class validated), an unknown key gets the closest field names of
    the model it sits in as a "did you mean".
    """
    out = []
    for item in error.errors(include_url=False):
        raw = tuple(item["loc"])
        extra = item["type"] == "extra_forbidden" and bool(raw)
        # An unknown key is the location's last part, whatever it looks like ("[" too).
        path = tuple(part for part in raw[:-1] if not _is_union_tag(part)) + raw[-1:]
        if not extra:
            path = tuple(part for part in path if not _is_union_tag(part))
        loc = prefix + path
        text = item["msg"]
        if item["type"] == "extra_forbidden":
            text = "unknown key (not a field here; check its spelling and indentation)"
            fields = _fields_at(model, path[:-1]) if model is not None and extra else []
            key = str(path[-1]) if extra else ""
            close = difflib.get_close_matches(key, fields, n=2, cutoff=0.6)
            if close:
                text = f"unknown key; did you mean {' or '.join(map(repr, close))}?"
        elif item["type"] == "missing":
            text = "required field is missing"
        out.append(lines.message(loc, text))
    return out


def _fields_at(model: Any, path: Location) -> list[str]:
    """The field names (aliases) of the pydantic model that ``path`` from ``model`` reaches."""
    annotation: Any = model
    for part in path:
        annotation = _strip_union(annotation)
        if _is_model(annotation):
            fields = {f.alias or n: f for n, f in annotation.model_fields.items()}
            field = fields.get(str(part)) or annotation.model_fields.get(str(part))
            if field is None:
                return []
            annotation = field.annotation
        elif typing.get_origin(annotation) in (dict, list, tuple, Mapping):
            annotation = typing.get_args(annotation)[
                -1 if typing.get_origin(annotation) is not list else 0
            ]
        else:
            return []
    annotation = _strip_union(annotation)
    if not _is_model(annotation):
        return []
    return [f.alias or n for n, f in annotation.model_fields.items()]


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel)


def _strip_union(annotation: Any) -> Any:
    """A union's model member (or its one other member besides None); else ``annotation``."""
    if typing.get_origin(annotation) not in (typing.Union, types.UnionType):
        return annotation
    members = [a for a in typing.get_args(annotation) if a is not type(None)]
    models = [a for a in members if _is_model(a)]
    return models[0] if models else members[0] if len(members) == 1 else annotation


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
