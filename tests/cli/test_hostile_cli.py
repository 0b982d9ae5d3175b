"""Hostile command-line arguments: every one ends in a clear error naming the argument or
the path, exit code 1 or 2, and no traceback."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tddp.cli import app

ROOT = Path(__file__).parents[2]
TOY = ROOT / "examples" / "tasks" / "toy-chain.yaml"
LEARN = ROOT / "tests" / "data" / "learn-task.yaml"
PLUGINS = ROOT / "tests" / "data" / "learn_plugins.py"
runner = CliRunner()


def clean(result, code: int = 1) -> str:
    """The output of a refusal: exit ``code``, no exception but the exit, no traceback."""
    assert result.exit_code == code, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    assert "Traceback" not in result.output
    return result.output


def plan(*args: str):
    return runner.invoke(app, ["plan", str(TOY), "--stage", "start", *args])


@pytest.mark.parametrize(
    ("state", "message"),
    [
        ('"x"', "--state must be a JSON object"),
        ("[[1]]", "--state: 0 must be a number"),
        ("1", "--state must be a JSON object"),
        ("null", "--state must be a JSON object"),
        ('{"p": null}', "--state: 'p' must be a number"),
        ('{"p": "0.1"}', "--state: 'p' must be a number"),
        ('{"p": [0.1]}', "--state: 'p' must be a number"),
        ('{"p": {"q": 1}}', "--state: 'p' must be a number"),
        ('{"p": true}', "--state: 'p' must be a number"),
        ('{"p": NaN}', "--state: 'p' must be finite"),
        ('{"p": Infinity}', "--state: 'p' must be finite"),
        ("[" * 30000 + "]" * 30000, "--state is nested too deeply"),
        ('{"p": 1e999}', "--state: 'p' must be finite"),
    ],
)
def test_plan_state_values_are_refused_naming_the_argument(state, message):
    assert message in clean(plan("--state", state))


@pytest.mark.parametrize(
    ("observed", "message"),
    [
        ("[1]", "--observed must be a JSON object"),
        ('"start"', "--observed must be a JSON object"),
        ('{"middle": "x"}', "--observed['middle'] must be a JSON object"),
        ('{"middle": {"q": NaN}}', "--observed['middle']: 'q' must be finite"),
    ],
)
def test_plan_observed_values_are_refused_naming_the_argument(observed, message):
    assert message in clean(plan("--state", '{"p": 0.1}', "--observed", observed))


@settings(max_examples=60, deadline=None)
@given(
    st.recursive(
        st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner),
        max_leaves=8,
    )
)
def test_hypothesis_any_json_state_plans_or_is_refused_cleanly(value):
    text = json.dumps(value)  # NaN and infinities as JSON's extensions
    result = plan("--state", text)
    assert result.exit_code in (0, 1), result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    if result.exit_code == 0:  # the plan (a bounds warning on stderr may precede it)
        assert '"stage": "start"' in result.output


def test_negative_seeds_and_episode_counts_are_usage_errors(tmp_path):
    assert "--seed" in clean(plan("--state", '{"p": 0.1}', "--seed", "-1"), code=2)
    db = str(tmp_path / "e.sqlite")
    for option in (["--seed", "-1"], ["-n", "-3"], ["-n", "1e12"], ["--max-failures", "-1"]):
        args = ["learn", str(LEARN), "--db", db, *(["-n", "2"] if option[0] != "-n" else [])]
        clean(runner.invoke(app, [*args, *option]), code=2)
    assert not (tmp_path / "e.sqlite").exists()


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (3 * 1024**3, 3 * 1024**3))


def test_a_huge_episode_count_costs_nothing_before_its_episodes_run(tmp_path):
    """``-n 10**12`` with an environment failing every episode: three episodes run and
    the run stops at --max-failures, within the 3 GB the list of indices would exceed."""
    spec = yaml.safe_load(LEARN.read_text())
    spec["environment"].update(plugin="flaky-simulated", fail_every=1)
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump(spec))
    args = ["learn", str(task), "-n", str(10**12), "--db", str(tmp_path / "e.sqlite"), "-q"]
    args += ["--max-failures", "3", "--plugins", str(PLUGINS)]
    code = "import sys; from tddp.cli import main; sys.argv = ['tddp', *sys.argv[1:]]; main()"
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_limited,
    )
    assert done.returncode == 1, done.stderr
    assert "stopped after 3 failed episodes in a row" in done.stderr
    assert "Traceback" not in done.stderr


def test_plan_refuses_another_tasks_database_unless_reused(tmp_path):
    db = tmp_path / "e.sqlite"
    clean(runner.invoke(app, ["learn", str(LEARN), "-n", "2", "--db", str(db), "-q"]), code=0)
    before = db.read_bytes()
    refused = clean(plan("--state", '{"p": 0.1}', "--db", str(db)))
    assert "holds episodes of another task" in refused and "--reuse-db" in refused
    assert db.read_bytes() == before
    reused = plan("--state", '{"p": 0.1}', "--db", str(db), "--reuse-db")
    assert reused.exit_code == 0, reused.output


@pytest.fixture
def database(tmp_path) -> Path:
    db = tmp_path / "e.sqlite"
    clean(runner.invoke(app, ["learn", str(TOY), "-n", "2", "--db", str(db), "-q"]), code=0)
    return db


def test_export_to_a_directory_or_into_a_file_is_refused_leaving_nothing(database, tmp_path):
    (tmp_path / "dir").mkdir()
    (tmp_path / "file").write_text("mine")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = clean(runner.invoke(app, ["export", str(database), "--json", str(tmp_path / "dir")]))
    assert "it is a directory" in out
    out = clean(runner.invoke(app, ["export", str(database), "--csv", str(tmp_path / "file")]))
    assert "is a file, not a directory" in out
    out = clean(
        runner.invoke(app, ["export", str(database), "--json", str(tmp_path / "file" / "x.json")])
    )
    assert "is a file, not a directory" in out
    # Refused before the database is opened: no -wal or -shm beside it, the file intact.
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "file").read_text() == "mine"


def test_output_folders_that_are_files_are_refused_with_the_path(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    outputs = [
        runner.invoke(app, ["new-task", "demo", "--dir", str(blocker)]),
        runner.invoke(app, ["plot", str(blocker)]),
        runner.invoke(
            app,
            [
                "experiment",
                str(ROOT / "tests/experiments/data/online.yaml"),
                "--out",
                str(blocker),
                "-q",
                "--no-plot",
            ],
        ),  # fmt: skip
        runner.invoke(app, ["suite", "run", "pouring", "st5", "--out", str(blocker), "-n", "1"]),
    ]
    for result in outputs:
        assert str(blocker) in clean(result), result.output
    assert blocker.read_text() == "mine"


@pytest.mark.parametrize(
    "content", ["{bad", "[1, 2]", '{"conditions": 3}', '{"conditions": [{"name": "a"}]}', "\x00"]
)
def test_plot_of_a_malformed_experiment_json_is_refused(tmp_path, content):
    (tmp_path / "experiment.json").write_text(content)
    out = clean(runner.invoke(app, ["plot", str(tmp_path)]))
    assert "experiment.json" in out
