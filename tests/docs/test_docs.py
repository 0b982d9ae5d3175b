"""The documentation's examples run, and the task-file reference covers the schema."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

import tddp
from tddp.core.schema import field_docs

DOCS = Path(__file__).parents[2] / "docs"
ROOT = Path(__file__).parents[2]


def blocks(path: Path, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", path.read_text(), flags=re.S)


def test_writing_a_plugin_example_runs():
    code = blocks(DOCS / "writing-a-plugin.md", "python")
    assert code
    for block in code:
        exec(compile(block, "writing-a-plugin.md", "exec"), {"__name__": "docs_example"})


def test_task_file_example_is_the_shipped_example_and_valid():
    example = [b for b in blocks(DOCS / "task-files.md", "yaml") if b.startswith("name:")]
    assert len(example) == 1
    shipped = yaml.safe_load((ROOT / "examples" / "tasks" / "toy-chain.yaml").read_text())
    assert yaml.safe_load(example[0]) == shipped
    task = tddp.load_task(yaml.safe_load(example[0]))
    assert task.name == "toy-chain"


def test_task_file_reference_lists_every_schema_field():
    text = (DOCS / "task-files.md").read_text()
    missing = [field for field in field_docs() if f"`{field}`" not in text]
    assert not missing, f"docs/task-files.md does not describe {missing}"


def test_architecture_page_is_linked_and_names_every_layer():
    import tomllib

    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text().split("\nexclude_docs")[0])["nav"]
    assert {"Architecture": "architecture.md"} in nav
    assert "(architecture.md)" in (DOCS / "index.md").read_text()
    page = (DOCS / "architecture.md").read_text()
    assert "```mermaid" in page
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = [c for c in config["contracts"] if c["type"] == "layers"]
    assert layers
    for layer in layers[0]["layers"]:
        for module in layer.split("|"):
            assert f"`{module.strip()}`" in page, f"docs/architecture.md misses {module}"


def test_planning_page_shows_todays_plan_json(monkeypatch):
    import json

    from typer.testing import CliRunner

    from tddp.cli import app

    page = (DOCS / "planning.md").read_text()
    command = "tddp plan examples/tutorial-1/slide.yaml --stage start --state '{\"x\": 0.6}'"
    assert f"`{command}`" in page
    (shown,) = (json.loads(block) for block in blocks(DOCS / "planning.md", "json"))
    monkeypatch.chdir(ROOT)
    done = CliRunner().invoke(
        app, ["plan", "examples/tutorial-1/slide.yaml", "--stage", "start",
              "--state", '{"x": 0.6}'],
    )  # fmt: skip
    assert done.exit_code == 0, done.output
    today = json.loads(done.stdout)
    assert list(today) == list(shown)
    assert shown.pop("seconds") >= 0 and today.pop("seconds") >= 0  # varies run to run
    assert today == shown
