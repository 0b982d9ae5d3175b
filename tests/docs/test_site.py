"""The documentation site builds with no warnings, and its generated pages cover the code."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

from tddp.core import registry
from tddp.core.schema import field_docs

ROOT = Path(__file__).parents[2]


def generator():
    spec = importlib.util.spec_from_file_location("gen_pages", ROOT / "docs/scripts/gen_pages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_mkdocs_builds_strict(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert "WARNING" not in output, output
    for page in ("", "cli/", "reference/task-file/", "reference/api/", "tutorials/1-yaml-task/"):
        assert (tmp_path / page / "index.html").exists(), page
    api = (tmp_path / "reference/api/index.html").read_text()
    assert "load_task" in api and "check_model" in api


def test_task_file_reference_has_every_schema_field_once():
    rows = generator().schema_fields()
    assert [row[0] for row in rows] == list(field_docs())
    page = generator().task_file_reference()
    for field, description in field_docs().items():
        assert f"| `{field}` |" in page
        assert " ".join(description.split()) in page


def test_task_file_reference_has_every_plugin_option():
    page = generator().task_file_reference()
    for entry in registry.entries():
        assert f"#### `{entry.name}` ({entry.kind})" in page
        for name, field in entry.factory.Config.model_fields.items():
            assert f"| `{field.alias or name}` |" in page, (entry.name, name)


def test_cli_reference_has_every_command_and_option():
    import typer

    from tddp.cli import app

    page = generator().cli_reference()
    root = typer.main.get_command(app)
    for name, command in root.commands.items():
        assert f"## `tddp {name}`" in page
        for sub in getattr(command, "commands", {}):
            assert f"## `tddp {name} {sub}`" in page
        for param in command.params:
            shown = param.name.upper() if param.param_type_name == "argument" else param.opts[0]
            assert f"`{shown}" in page, (name, shown)
    assert "## `tddp new-task`" in page
    for param in root.params:  # the options of tddp itself, e.g. --version
        assert f"| `{param.opts[0]}` |" in page, param.opts
    assert "| `--version` |" in page


def test_performance_tables_follow_the_results(tmp_path):
    gen = generator()
    results = tmp_path / "results"
    results.mkdir()
    (results / "demo.json").write_text(
        '{"when": "now", "machine": {"cores": 2}, "columns": ["a", "b"], "rows": [[1, 0.5]]}'
    )
    table = gen.bench_tables("demo", results)
    assert "| a | b |" in table and "| 1 | 0.5 |" in table
    assert "run `python bench/missing.py`" in gen.bench_tables("missing", results)


def test_generated_pages_are_committed_and_current(tmp_path):
    # A fresh process: the test session registers plugins of its own.
    import subprocess
    import sys

    script = ROOT / "docs" / "scripts" / "gen_pages.py"
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    for uri in generator().GENERATED:
        committed = ROOT / "docs" / uri
        assert committed.is_file(), f"docs/{uri} is missing: python docs/scripts/gen_pages.py docs"
        assert committed.read_text() == (tmp_path / uri).read_text(), (
            f"docs/{uri} differs from the code: python docs/scripts/gen_pages.py docs"
        )


def test_api_reference_covers_the_public_surface():
    import tddp
    import tddp.testing

    page = generator()._api().api_reference()
    for name in tddp.__all__:
        assert f"### tddp.{name}\n" in page, name
    for name in ("check_model", "check_environment", "check_planner"):
        assert f"### tddp.testing.{name}\n" in page
    assert ":::" not in page and "][tddp." not in page  # plain Markdown, links resolved
    assert "**Args:**" in page and "- `stage`:" in page
