"""The command line's help, version and hints read as a CLI's, not as Python's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

import tddp
from tddp.cli import app
from tddp.core.errors import ValidationError

ROOT = Path(__file__).parents[2]
LEARN = ROOT / "tests" / "data" / "learn-task.yaml"
runner = CliRunner()


def _commands():
    root = typer.main.get_command(app)
    for name, command in root.commands.items():
        subs = getattr(command, "commands", None)
        if subs:
            yield from ([name, sub] for sub in subs)
        else:
            yield [name]


@pytest.mark.parametrize("words", list(_commands()), ids=" ".join)
def test_every_help_has_cli_types_and_an_example(words):
    shown = runner.invoke(app, [*words, "--help"], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    assert not re.search(r"<(bool|int|str|float|path|list\[[^]]*\])>", shown.output)
    usage = next(line for line in shown.output.splitlines() if "Usage:" in line)
    assert "{" not in usage
    assert f"Example: tddp {' '.join(words)}" in shown.output


def _help_paragraphs(words):
    import inspect

    command = typer.main.get_command(app)
    for word in words:
        command = command.commands[word]
    return [" ".join(p.split()) for p in inspect.cleandoc(command.help).split("\n\n")]


@pytest.mark.parametrize("words", list(_commands()), ids=" ".join)
def test_every_help_paragraph_is_wrapped_by_the_terminal_not_the_source(words):
    shown = runner.invoke(app, [*words, "--help"], env={"COLUMNS": "2000"})
    lines = [" ".join(line.split()) for line in shown.output.splitlines()]
    for paragraph in _help_paragraphs(words):
        assert any(paragraph in line for line in lines), (paragraph, shown.output)


def test_a_help_paragraph_wrapped_in_the_source_reads_as_one():
    demo = tddp.command_app()

    @demo.command()
    def wrapped():
        """First line.

        A paragraph the source wraps
        at its own width, mid-sentence.
        """

    shown = runner.invoke(demo, ["--help"], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    assert "A paragraph the source wraps at its own width, mid-sentence." in shown.output


def test_version():
    shown = runner.invoke(app, ["--version"])
    assert shown.exit_code == 0 and shown.stdout.strip() == f"tddp {tddp.__version__}"


@pytest.mark.parametrize("module", ["tddp", "tddp.cli"])
def test_python_m_runs_the_command(module):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", module, "--version"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"tddp {tddp.__version__}"


def _problems(tmp_path, old, new):
    path = tmp_path / "task.yaml"
    path.write_text(LEARN.read_text().replace(old, new))
    with pytest.raises(ValidationError) as caught:
        tddp.load_task(path)
    return caught.value.problems


def test_misspelled_fields_get_a_did_you_mean(tmp_path):
    assert "processes:\n" in LEARN.read_text()
    top = _problems(tmp_path, "processes:\n", "proceses:\n")
    assert any("proceses: unknown key; did you mean 'processes'?" in p for p in top)
    nested = _problems(tmp_path, "    action: {u", "    acton: {u")
    assert any("stages.start.acton: unknown key; did you mean 'action'?" in p for p in nested)
    option = _problems(tmp_path, "samples: 64", "sampels: 64")
    assert any("planner.sampels: unknown key; did you mean 'samples'?" in p for p in option)
    nothing_close = _problems(tmp_path, "processes:\n", "zzzzzz:\n")
    assert any("zzzzzz: unknown key (not a field here" in p for p in nothing_close)


def test_an_unknown_plugin_hints_at_plugins_option(tmp_path):
    problems = _problems(tmp_path, "plugin: random, samples", "plugin: zoom, samples")
    assert any(
        "unknown planner plugin 'zoom'" in p and "--plugins MODULE.py" in p for p in problems
    )


def test_suite_list_shows_task_names_and_descriptions():
    listed = runner.invoke(app, ["suite", "list"])
    assert listed.exit_code == 0, listed.output
    header = listed.stdout.splitlines()[1]
    assert "description" in header
    row = next(line for line in listed.stdout.splitlines() if "st5-wide" in line)
    assert "pouring-st5-wide" in row and "A wider receiver." in row and ".yaml" not in row


def test_suite_run_shorter_than_the_window_labels_what_each_mean_covers(tmp_path):
    from tddp.core import suites

    @tddp.suite("tiny-window")
    def _tiny():
        return {"learn": LEARN}

    try:
        result = runner.invoke(
            app,
            ["suite", "run", "tiny-window", "-n", "3", "--out", str(tmp_path)],
            env={"COLUMNS": "200"},
        )
        assert result.exit_code == 0, result.output
        assert "first 3 mean" in result.output and "last 3 mean" in result.output
        assert "first 10" not in result.output
        assert "total reward per episode: higher is better" in result.output
    finally:
        suites._suites.pop("tiny-window", None)
