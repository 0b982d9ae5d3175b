"""The Python API page (docs/reference/api.md) as plain Markdown, from the docstrings.

The committed page reads on a code host; the site renders the same objects with
mkdocstrings (``api_directives``), so both list the same things. Docstrings are
Google-style: their Args/Returns/Raises sections become lists, reST literals and roles
code spans, and cross-references (`` [`Plan`][tddp.Plan] ``) links within the page.
"""

from __future__ import annotations

import importlib
import inspect
import re

#: The page: sections of documented objects, by dotted name, in order.
SECTIONS: list[tuple[str, list[str]]] = [
    (
        "Tasks",
        [
            "tddp.load_task",
            "tddp.Task",
            "tddp.Evaluation",
            "tddp.Plan",
            "tddp.Problem",
            "tddp.BatchEvaluation",
            "tddp.Criterion",
            "tddp.ACTION_TOLERANCE",
        ],
    ),
    (
        "Task definitions",
        ["tddp.TaskSpec", "tddp.Stage", "tddp.Process", "tddp.Bifurcation", "tddp.EvaluationSpec"],
    ),
    (
        "Learning and the database",
        [
            "tddp.learn",
            "tddp.Result",
            "tddp.run_episodes",
            "tddp.EpisodeResult",
            "tddp.EpisodeCallback",
            "tddp.Database",
        ],
    ),
    (
        "Plugins",
        [
            "tddp.model",
            "tddp.reward",
            "tddp.planner",
            "tddp.environment",
            "tddp.executor",
            "tddp.Executor",
            "tddp.Outcome",
            "tddp.function_model",
            "tddp.function_reward",
            "tddp.make",
            "tddp.PluginConfig",
            "tddp.Model",
            "tddp.Reward",
            "tddp.Planner",
            "tddp.Environment",
            "tddp.ProcessContext",
            "tddp.StageContext",
            "tddp.suite",
            "tddp.command_app",
        ],
    ),  # fmt: skip
    (
        "Checking a plugin",
        [
            "tddp.testing.check_model",
            "tddp.testing.ModelReport",
            "tddp.testing.check_environment",
            "tddp.testing.EnvironmentReport",
            "tddp.testing.check_planner",
            "tddp.testing.PlannerReport",
        ],
    ),  # fmt: skip
    (
        "Errors",
        [
            "tddp.TddpError",
            "tddp.ValidationError",
            "tddp.GraphError",
            "tddp.PluginError",
            "tddp.DatabaseError",
            "tddp.EpisodeFailure",
            "tddp.PluginFault",
        ],
    ),  # fmt: skip
]

_ROLE = re.compile(r":(?:class|meth|func|attr|mod|exc|data|obj):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_XREF = re.compile(r"\[([^\]]+)\]\[([\w.]+)\]")
_SECTION = re.compile(
    r"^(Args|Arguments|Parameters|Returns|Yields|Raises|Attributes|Examples?|Note|Notes):\s*$"
)
_ITEM = re.compile(r"^([\w*]+)(\s*\([^)]*\))?:\s*(.*)$")


#: Where a documented constant is defined: its description is the string literal after
#: its assignment there (an attribute docstring, as mkdocstrings reads it).
CONSTANTS = {"tddp.ACTION_TOLERANCE": "tddp.core.nodes"}


def _constant_doc(name: str) -> str:
    """The attribute docstring of constant ``name`` in its defining module."""
    import ast

    module = importlib.import_module(CONSTANTS[name])
    body = ast.parse(inspect.getsource(module)).body
    short = name.rsplit(".", 1)[1]
    for node, after in zip(body, body[1:], strict=False):
        targets = node.targets if isinstance(node, ast.Assign) else []
        if any(isinstance(t, ast.Name) and t.id == short for t in targets):
            if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                return inspect.cleandoc(after.value.value)
    raise LookupError(f"{name}: no docstring after its assignment in {module.__name__}")


def _resolve(name: str):
    module, _, attribute = name.rpartition(".")
    return getattr(importlib.import_module(module), attribute)


def anchor(title: str) -> str:
    """The anchor GitHub and mkdocs both give a heading of plain words, dots and _."""
    return re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")


def _links(text: str, documented: set[str]) -> str:
    def link(match: re.Match) -> str:
        label, target = match.group(1), match.group(2)
        if target in documented:
            return f"[{label}](#{anchor(target)})"
        return label if label.startswith("`") else f"`{label}`"

    return _XREF.sub(link, _LITERAL.sub(r"`\1`", _ROLE.sub(r"`\1`", text)))


def docstring_markdown(doc: str, documented: set[str]) -> list[str]:
    """A Google-style docstring as Markdown lines."""
    lines = doc.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = _SECTION.match(lines[i].strip()) if not lines[i].startswith(" ") else None
        if not match:
            out.append(_links(lines[i], documented))
            i += 1
            continue
        out += [f"**{match.group(1)}:**", ""]
        i += 1
        body = []
        while i < len(lines) and (not lines[i].strip() or lines[i].startswith(" ")):
            body.append(lines[i])
            i += 1
        while body and not body[-1].strip():
            body.pop()
        items: list[str] = []
        indent = min((len(b) - len(b.lstrip()) for b in body if b.strip()), default=0)
        for line in body:
            text = line[indent:] if line.strip() else ""
            item = _ITEM.match(text) if text and not text[0].isspace() else None
            if item and match.group(1) not in (
                "Returns",
                "Yields",
                "Example",
                "Examples",
                "Note",
                "Notes",
            ):
                items.append(f"- `{item.group(1)}`{item.group(2) or ''}: {item.group(3)}")
            elif items and text.strip():
                items[-1] += " " + text.strip()
            elif text.strip():
                items.append(text.strip() if not items else text.strip())
        out += [_links(item, documented) for item in items] + [""]
    return out


def _signature(name: str, obj) -> str | None:
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    # Postponed annotations arrive as strings: shown without their quotes.
    text = re.sub(r"(: |-> )'([^']*)'", r"\1\2", str(signature)).replace("NoneType", "None")
    short = name.rsplit(".", 1)[1]
    return f"{short}{text}"


def _is_model(obj) -> bool:
    return inspect.isclass(obj) and hasattr(obj, "model_fields")


def _members(cls) -> list[tuple[str, object]]:
    """Public methods and properties a class defines itself, with a docstring."""
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        target = value.fget if isinstance(value, property) else value
        if isinstance(target, staticmethod | classmethod):
            target = target.__func__
        if callable(target) and getattr(target, "__doc__", None) and not inspect.isclass(target):
            out.append((name, value))
    return out


def api_reference() -> str:
    """The page, as committed."""
    documented = {name for _, names in SECTIONS for name in names}
    lines = [
        "# Python API",
        "",
        "The public surface is what `import tddp` exports (`tddp.__all__`) and the",
        "checkers of `tddp.testing`; everything else is internal. This page is generated",
        "from the docstrings by `python docs/scripts/gen_pages.py docs`; a test fails when",
        "it differs from the code.",
        "",
    ]
    for section, names in SECTIONS:
        lines += [f"## {section}", ""]
        for name in names:
            obj = _resolve(name)
            lines += [f"### {name}", ""]
            if name in CONSTANTS:
                lines += ["```python", f"{name.rsplit('.', 1)[1]} = {obj!r}", "```", ""]
                lines += docstring_markdown(_constant_doc(name), documented) + [""]
                continue
            if _is_model(obj):
                fields = ", ".join(f"`{f.alias or n}`" for n, f in obj.model_fields.items())
                text = f"A pydantic model; fields: {fields}." if fields else "A pydantic model."
                if obj.__module__ == "tddp.core.schema":
                    text += " The [task-file reference](task-file.md) describes each."
                lines += [text, ""]
            else:
                signature = _signature(name, obj)
                if signature:
                    lines += ["```python", signature, "```", ""]
            lines += docstring_markdown(inspect.getdoc(obj) or "", documented) + [""]
            if inspect.isclass(obj) and not issubclass(obj, BaseException):
                for member, value in _members(obj):
                    target = value.fget if isinstance(value, property) else value
                    if isinstance(target, staticmethod | classmethod):
                        target = target.__func__
                    short = name.rsplit(".", 1)[1]
                    lines += [f"#### {short}.{member}", ""]
                    if isinstance(value, property):
                        lines += ["A property.", ""]
                    elif not _is_model(obj) or member not in ("model_post_init",):
                        signature = _signature(f"{short}.{member}", target)
                        if signature:
                            lines += [
                                "```python",
                                signature.replace("(self, ", "(").replace("(self)", "()"),
                                "```",
                                "",
                            ]
                    lines += docstring_markdown(inspect.getdoc(target) or "", documented) + [""]
    text = "\n".join(lines)
    return re.sub(r"\n{3,}", "\n\n", text).rstrip() + "\n"


def api_directives() -> str:
    """The same page for the site, rendered by mkdocstrings."""
    lines = ["# Python API", "", "The public surface is what `import tddp` exports "
             "(`tddp.__all__`) and the checkers of `tddp.testing`; everything else is "
             "internal.", ""]  # fmt: skip
    for section, names in SECTIONS:
        lines += [f"## {section}", ""]
        for name in names:
            lines += [f"::: {name}", ""]
    return "\n".join(lines)


__all__ = ["SECTIONS", "anchor", "api_directives", "api_reference", "docstring_markdown"]
