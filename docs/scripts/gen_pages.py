"""Generated documentation pages, so that they cannot drift from the code.

Used as a mkdocs hook (``hooks:`` in mkdocs.yml) and by the tests:

- ``reference/task-file.md``: every field of the task-file schema (``tddp.core.schema``),
  with its type, default and description, then every registered plugin's options from its
  pydantic ``Config``;
- ``cli.md``: every ``tddp`` command, argument and option, from the typer app;
- ``reference/api.md``: the public Python API from its docstrings (``gen_api.py``); the
  site renders the same objects with mkdocstrings instead;

all three committed under docs/ (so that they read on a code host too) and checked for drift
by tests/docs/test_site.py;
and, on request, the tables of ``performance.md``: between ``<!-- bench: NAME -->`` and
``<!-- /bench -->`` go the tables of ``bench/results/NAME.json``, the last run of
``bench/NAME.py`` (results are not committed, so the page keeps the tables it was given).

    python docs/scripts/gen_pages.py docs           # refresh the committed generated pages
    python docs/scripts/gen_pages.py --performance  # refresh docs/performance.md's tables
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GENERATED = ("reference/task-file.md", "cli.md", "reference/api.md")
_BENCH = re.compile(r"(<!-- bench: ([\w-]+) -->\n).*?(<!-- /bench -->)", re.S)


# ---------------------------------------------------------------- task-file reference


def _type_name(annotation) -> str:
    text = repr(annotation) if not isinstance(annotation, type) else annotation.__name__
    text = re.sub(r"<class '([\w.]+)'>", r"\1", text)
    text = text.replace("typing.", "").replace("collections.abc.", "")
    text = re.sub(r"tddp\.[\w.]+\.", "", text)
    return text.replace("NoneType", "None")


def _default(field) -> str:
    from pydantic_core import PydanticUndefined

    if field.is_required():
        return "required"
    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return "required"
    else:
        value = field.default
    if hasattr(value, "model_dump"):
        value = value.model_dump()
    return f"`{json.dumps(value, default=str)}`"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def schema_fields() -> list[tuple[str, str, str, str]]:
    """Every schema field, dotted as in ``field_docs()``: (key, type, default, description)."""
    from tddp.core.schema import Bifurcation, EvaluationSpec, Process, Stage, TaskSpec

    nested = {
        "stages": (Stage, ".*."),
        "bifurcation": (Bifurcation, "."),
        "processes": (Process, "[]."),
        "evaluation": (EvaluationSpec, "."),
    }
    rows = []

    def walk(model, prefix: str) -> None:
        for name, field in model.model_fields.items():
            key = f"{prefix}{field.alias or name}"
            kind = _type_name(field.annotation)
            if "plugin block" in (field.description or "").lower():
                kind = "plugin block" + (" | None" if kind.startswith("Optional") else "")
            rows.append((key, kind, _default(field), field.description or ""))
            sub = nested.get(name) if model in (TaskSpec, Stage) else None
            if sub:
                walk(sub[0], key + sub[1])

    walk(TaskSpec, "")
    return rows


def plugin_options() -> list[tuple[str, str, str, list[tuple[str, str, str, str]]]]:
    """Every registered plugin: (kind, name, origin, [(option, type, default, description)])."""
    from tddp.core import registry

    out = []
    for entry in registry.entries():
        options = [
            (
                field.alias or name,
                _type_name(field.annotation),
                _default(field),
                field.description or "",
            )
            for name, field in entry.factory.Config.model_fields.items()
        ]
        out.append((entry.kind, entry.name, entry.origin, options))
    return out


def task_file_reference() -> str:
    lines = [
        "# Task-file reference",
        "",
        "This page is generated from the pydantic schema (`tddp.core.schema`) and from the",
        "`Config` of every registered plugin by `python docs/scripts/gen_pages.py docs`; a",
        "test fails when it differs from the code. [Task files](../task-files.md) explains",
        "the format with an example.",
        "",
        "## Fields",
        "",
        "`stages.*.state` is the field `state` of every stage; `processes[].model` the field",
        "`model` of every process. A *plugin block* is `{plugin: NAME, ...options}`.",
        "",
        "| field | type | default | description |",
        "|---|---|---|---|",
    ]
    for key, kind, default, description in schema_fields():
        lines.append(f"| `{key}` | `{_cell(kind)}` | {default} | {_cell(description)} |")
    lines += [
        "",
        "## Plugin options",
        "",
        "The options each registered plugin accepts in its block (unknown options are",
        "errors). `tddp plugins` lists the plugins of your own environment.",
        "",
    ]
    kinds = {"model": "processes[].model", "reward": "stages.*.reward", "planner": "planner"}
    kinds |= {"environment": "environment", "executor": "experiment files"}
    current = None
    for kind, name, origin, options in plugin_options():
        if kind != current:
            lines += [f"### {kind.capitalize()}s", "", f"Used in `{kinds.get(kind, kind)}`.", ""]
            current = kind
        lines += [f"#### `{name}` ({kind})", "", f"From `{origin}`.", ""]
        if not options:
            lines += ["No options.", ""]
            continue
        lines += ["| option | type | default | description |", "|---|---|---|---|"]
        for option, kind_, default, description in options:
            lines.append(f"| `{option}` | `{_cell(kind_)}` | {default} | {_cell(description)} |")
        lines.append("")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- CLI reference


def _is_group(command) -> bool:
    return hasattr(command, "commands")


def _is_argument(param) -> bool:
    return param.param_type_name == "argument"


def _metavar(param) -> str:
    from tddp.cli import metavar

    return metavar(param) or ""


def _commands(group, prefix: str):
    for name, command in group.commands.items():
        path = f"{prefix} {name}"
        yield path, command
        if _is_group(command):
            yield from _commands(command, path)


def cli_reference() -> str:
    import typer

    from tddp.cli import app

    root = typer.main.get_command(app)
    lines = [
        "# Command line",
        "",
        "This page is generated from the `tddp` command itself by",
        "`python docs/scripts/gen_pages.py docs`; a test fails when it differs from the",
        "command. Every command also answers `--help`.",
        "",
        f"`tddp` — {root.help}",
        "",
        "```",
        "tddp [OPTIONS] COMMAND [ARGS]...",
        "```",
        "",
        "| option | help |",
        "|---|---|",
    ]
    for param in root.params:
        lines.append(f"| `{', '.join(param.opts)}` | {_cell(param.help or '')} |")
    lines += [
        "| `--help` | Show the help of `tddp` or of any command, e.g. `tddp plan --help`. |",
        "",
    ]
    for path, command in _commands(root, "tddp"):
        lines += [f"## `{path}`", ""]
        if _is_group(command):
            lines += [_cell(command.help or ""), "", "Subcommands: "]
            lines[-1] += ", ".join(f"`{path} {n}`" for n in command.commands)
            lines.append("")
            continue
        usage = " ".join(p.name.upper() for p in command.params if _is_argument(p))
        lines += [
            _cell(command.help or ""),
            "",
            "```",
            f"{path} [OPTIONS] {usage}".rstrip(),
            "```",
            "",
        ]
        lines += ["| argument / option | help | default |", "|---|---|---|"]
        for param in command.params:
            if _is_argument(param):
                name = f"`{param.name.upper()}`"
                text = getattr(param, "help", "") or ""
            else:
                names = ", ".join(param.opts + param.secondary_opts)
                if not getattr(param, "is_flag", False):
                    names += f" {_metavar(param)}"
                name = f"`{names}`"
                text = param.help or ""
                if param.multiple and "repeated" not in text:
                    text += " (may be repeated)"
            if param.required:
                default = "required"
            elif param.default in (None, ()) or param.default == []:
                default = ""
            else:
                default = f"`{param.default}`"
            lines.append(f"| {name} | {_cell(text)} | {default} |")
        lines.append("")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- benchmark tables


def _format(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_format(v) for v in value)
    return _cell(value)


def _table(columns: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(_cell(c) for c in columns) + " |"]
    lines.append("|" + "---|" * len(columns))
    lines += ["| " + " | ".join(_format(v) for v in row) + " |" for row in rows]
    return lines


def bench_tables(name: str, results: Path | None = None) -> str:
    """The tables of ``bench/results/NAME.json`` as markdown."""
    path = (results or ROOT / "bench" / "results") / f"{name}.json"
    if not path.exists():
        return f"*No results yet: run `python bench/{name}.py`.*\n"
    data = json.loads(path.read_text())
    machine = data.get("machine", {})
    facts = ", ".join(f"{k} {v}" for k, v in machine.items() if k != "load_average")
    when = data.get("when")
    lines = [f"*Measured{' ' + when if when else ''} ({facts}).*", ""]
    if "columns" in data:
        lines += _table(data["columns"], data["rows"]) + [""]
    for key, value in data.items():
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            columns = list(dict.fromkeys(k for row in value for k in row))
            lines += [f"`{key}`:", ""]
            lines += _table(columns, [[row.get(c, "") for c in columns] for row in value]) + [""]
    scalars = {
        k: v
        for k, v in data.items()
        if k not in ("benchmark", "when", "columns", "rows") and isinstance(v, int | float | str)
    }
    if scalars:
        lines += [", ".join(f"{k}: {_format(v)}" for k, v in scalars.items()), ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- mkdocs hooks


def _api():
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_api", Path(__file__).with_name("gen_api.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def pages() -> dict[str, str]:
    """The generated pages by their path under docs/, as committed."""
    return {
        "reference/task-file.md": task_file_reference(),
        "cli.md": cli_reference(),
        "reference/api.md": _api().api_reference(),
    }


def on_files(files, config):
    from mkdocs.structure.files import File

    site = {**pages(), "reference/api.md": _api().api_directives()}  # mkdocstrings renders it
    for uri, content in site.items():
        existing = files.get_file_from_path(uri)
        if existing is not None:
            files.remove(existing)
        files.append(File.generated(config, uri, content=content))
    return files


def refresh_performance(path: Path = ROOT / "docs" / "performance.md") -> None:
    """Replace the tables between the bench markers of ``path`` with the latest results."""
    text = path.read_text()

    def table(match: re.Match) -> str:
        results = ROOT / "bench" / "results" / f"{match.group(2)}.json"
        if not results.exists():
            return match.group(0)
        return match.group(1) + "\n" + bench_tables(match.group(2)) + "\n" + match.group(3)

    path.write_text(_BENCH.sub(table, text))


def main(argv: list[str]) -> None:
    if argv == ["--performance"]:
        refresh_performance()
        return
    out = Path(argv[0] if argv else "site-pages")
    for uri, content in pages().items():
        path = out / uri
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(content)
        print(path)


if __name__ == "__main__":
    main(sys.argv[1:])
