"""Hostile experiment files: `load_experiment` (`tddp experiment --check`) refuses each with
a located error; names cannot move outputs out of the results folder; a file cannot
choose the host the executor talks to."""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tddp.cli import app
from tddp.core.errors import TddpError, ValidationError
from tddp.experiments import load_experiment, plot_results, run_experiment
from tddp.experiments.schema import MAX_NAME, MAX_TRIALS, folder_name

DATA = Path(__file__).parent / "data"
TASK = DATA.parent.parent / "data" / "learn-task.yaml"
OFFLINE = f"""\
name: tiny
task: {TASK}
kind: offline
trials: 1
offline:
  model_sets: {{M: 2}}
conditions:
  A:
"""
LOCATED = re.compile(r"^\S+\.yaml:\d+: ")


def refused(text: str, tmp_path, match: str, **options) -> str:
    path = tmp_path / "exp.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValidationError) as caught:
        load_experiment(path, **options)
    message = str(caught.value)
    assert re.search(match, message), message
    assert all(LOCATED.match(p) for p in caught.value.problems), caught.value.problems
    return message


def test_the_base_experiment_is_valid(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text(OFFLINE)
    assert [c.name for c in load_experiment(path).conditions] == ["A"]


@pytest.mark.parametrize(
    "old, new, match",
    [
        (
            "model_sets: {M: 2}",
            "model_sets: {M: 2}\n  random_planner: {plugin: os.system}",
            r":7: offline\.random_planner\.plugin: .*os\.system",
        ),
        (
            "model_sets: {M: 2}",
            "model_sets: {M: 2}\n  random_planner: {plugin: random, samples: 1.0e+12}",
            r"offline\.random_planner\.samples: .*less than or equal",
        ),
        (
            "model_sets: {M: 2}",
            "model_sets: {M: 2}\n  random_planner: {plugin: random, typo: 1}",
            r"offline\.random_planner\.typo: unknown key",
        ),
        (
            "model_sets: {M: 2}",
            "model_sets: {M: 2}\n  random_planner: {plugin: [random]}",
            r"offline\.random_planner\.plugin: a planner plugin is named by a string",
        ),
        ("  A:\n", "  A:\nexecutor: {plugin: {a: 1}}\n", r":9: executor\.plugin: .*by a string"),
        ("trials: 1", "trials: 1.0e+9", rf":4: trials: .*less than or equal to {MAX_TRIALS}"),
        ("trials: 1", "trials: 1000000000", r":4: trials: "),
        ("{M: 2}", "{M: 1000000000000}", r"model_sets: .*needs 1 to 1000000 episodes"),
        ("  A:\n", '  A: {task: "x\\0y.yaml"}\n', r":8: conditions\.A\.task: .*control"),
        (f"task: {TASK}", 'task: "a\\x1b.yaml"', r":2: task: .*control characters"),
        ("  A:\n", "  A: {task: " + "d/" * 3000 + "t.yaml}\n", r"conditions\.A\.task: "),
        ("name: tiny", "name: " + "n" * (MAX_NAME + 1), r":1: name: String should have at most"),
        (
            "  A:\n",
            "  A: {override: {stages: {end: {reward: {weight: {r: .nan}}}}}}\n",
            r":8: conditions\.A\.override\.stages\.end\.reward\.weight\.r: .*finite",
        ),
        (
            "  A:\n",
            "  A: {environment: {initial: {nowhere: {p: 0}}}}\n",
            r"environment 'simulated': initial given for 'nowhere'",
        ),
        (
            "  A:\n",
            "  A: {environment: {noise: {end: [0.1, 0.1]}}}\n",
            r"noise of 'end': one std or 1",
        ),
        (
            "  A:\n",
            "  A: {override: {stages: {start: {state: {p: [-1.0e308, 1.0e308]}}}}}\n",
            r":8: conditions\.A\.override\.stages\.start\.state: .*finite and within",
        ),
        (
            "  A:\n",
            "  A: {planner: {plugin: cma, sigma: .inf}}\n",
            r":8: conditions\.A\.planner\.sigma: .*finite",
        ),
    ],
)
def test_the_check_refuses(old, new, match, tmp_path):
    assert old in OFFLINE
    refused(OFFLINE.replace(old, new, 1), tmp_path, match)


def test_a_pouring_condition_with_the_wrong_stages_is_refused(tmp_path):
    pytest.importorskip("tddp_pouring")
    text = OFFLINE.replace("  A:\n", "  A: {environment: {plugin: pouring}}\n")
    refused(text, tmp_path, r"environment 'pouring': pouring st5: the task's stages are start")


def test_the_check_command_reports_instead_of_a_traceback(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text(OFFLINE.replace("trials: 1", "trials: 1.0e+9"))
    result = CliRunner().invoke(app, ["experiment", str(path), "--check"])
    assert (
        result.exit_code == 1
        and result.exception is None
        or isinstance(result.exception, SystemExit)
    )
    assert "trials" in result.output and "Traceback" not in result.output


# -- the executor's address -------------------------------------------------------


def test_an_address_in_the_file_is_refused_unless_allowed(tmp_path):
    text = OFFLINE + "executor: {plugin: dask, address: 'tcp://198.51.100.7:8786'}\n"
    refused(text, tmp_path, r":9: executor\.address: an experiment file cannot name")
    experiment = load_experiment(tmp_path / "exp.yaml", allow_address=True)
    assert experiment.spec.executor["address"] == "tcp://198.51.100.7:8786"


def test_an_unreachable_scheduler_is_a_clean_error(tmp_path):
    pytest.importorskip("distributed")
    import dask

    path = tmp_path / "exp.yaml"
    path.write_text(OFFLINE)
    experiment = load_experiment(path)
    block = {"plugin": "dask", "address": "tcp://127.0.0.1:9"}  # discard port: nothing listens
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        with pytest.raises(TddpError, match=r"dask: cannot reach the scheduler at"):
            run_experiment(experiment, tmp_path / "out", block, progress=False)


# -- names and output paths ----------------------------------------------------------


@pytest.mark.parametrize(
    "name, folder",
    [
        ("../..", "experiment"),
        ("/abs/path", "abs-path"),
        ("..\\..\\win", "win"),
        ("a/../../b", "a-..-..-b"),
        ("~root", "root"),
        ("", "experiment"),
        (".hidden", "hidden"),
    ],
)
def test_folder_names_are_safe(name, folder):
    assert folder_name(name, "experiment") == folder


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_any_name_stays_inside_the_folder(name):
    folder = folder_name(name, "experiment")
    assert folder and len(folder) <= MAX_NAME
    root = Path("/results").resolve()
    assert (root / folder).resolve().parent == root
    assert folder not in (".", "..") and "/" not in folder and "\x00" not in folder


def test_a_hostile_name_writes_only_inside_the_results_folder(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    path = work / "exp.yaml"
    text = OFFLINE.replace("name: tiny", "name: ../../escaped").replace("{M: 2}", "{M: 4}")
    path.write_text(text)
    before = set(tmp_path.rglob("*"))
    result = CliRunner().invoke(
        app, ["experiment", str(path), "--quiet", "--executor", "local", "--workers", "0"]
    )
    assert result.exit_code == 0, result.output
    new = set(tmp_path.rglob("*")) - before
    results = work / "runs" / "escaped"  # folder_name("../../escaped")
    outside = [p for p in new if p != work / "runs" and not p.is_relative_to(results)]
    assert not outside and new
    figures = plot_results(results)
    assert figures and all(f.is_relative_to(results / "figures") for f in figures)
    assert all(f.name.startswith("escaped-") for f in figures)


# -- plotting what can be plotted ----------------------------------------------------------


@pytest.mark.parametrize(
    "task, episodes",
    [(TASK, 2), (TASK.parents[1].parent / "examples" / "tasks" / "toy-chain.yaml", 3)],
    ids=["too-few-episodes-for-lwr", "analytic-models-only"],
)
def test_plotting_draws_what_it_can_and_says_what_it_cannot(task, episodes, tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text(OFFLINE.replace(str(TASK), str(task)).replace("{M: 2}", f"{{M: {episodes}}}"))
    out = tmp_path / "out"
    report = run_experiment(load_experiment(path), out, {"plugin": "local", "workers": 0})
    assert not report.failed
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        figures = plot_results(out)
    assert any(f.name == "tiny-bars.png" for f in figures)
    drawn = any("surface" in f.name for f in figures)
    said = [str(w.message) for w in caught if "not drawn" in str(w.message)]
    assert drawn or said, "the surface was neither drawn nor reported"


# -- a dead scheduler, git's index lock, an experiment whose every episode fails ---------


def test_a_scheduler_address_is_given_up_after_the_connect_timeout(tmp_path, monkeypatch):
    """distributed waits 30 s by default; the executor passes its own connect_timeout
    (5 s unless the executor block says otherwise) and names the address when it fails."""
    distributed = pytest.importorskip("distributed")
    from tddp.plugins.executors import dask as dask_executor

    waited = []

    def client(address, timeout=None, **options):
        waited.append(timeout)
        raise OSError(f"Timed out trying to connect to {address} after {timeout} s")

    monkeypatch.setattr(distributed, "Client", client)
    path = tmp_path / "exp.yaml"
    path.write_text(OFFLINE)
    experiment = load_experiment(path)
    for block, seconds in (
        ({"plugin": "dask", "address": "tcp://127.0.0.1:1"}, dask_executor.CONNECT_TIMEOUT),
        ({"plugin": "dask", "address": "tcp://127.0.0.1:1", "connect_timeout": 2}, 2),
    ):
        with pytest.raises(TddpError) as caught:
            run_experiment(experiment, tmp_path / "out", block, progress=False)
        assert str(caught.value).startswith(
            f"dask: cannot reach the scheduler at 'tcp://127.0.0.1:1' within {seconds:g} s"
        )
        assert waited[-1] == seconds
    assert dask_executor.CONNECT_TIMEOUT <= 10


def test_the_revision_is_read_without_git_optional_locks(tmp_path, monkeypatch):
    """``git status`` refreshes the index under .git/index.lock unless told not to; a
    ``git`` first on PATH records how it is called and whether it may take the lock."""
    import shutil

    from tddp.experiments.run import git_revision

    real = shutil.which("git")
    if real is None:
        pytest.skip("no git")
    log = tmp_path / "calls.txt"
    fake = tmp_path / "bin" / "git"
    fake.parent.mkdir()
    fake.write_text(
        "#!/bin/sh\n"
        f'echo "GIT_OPTIONAL_LOCKS=$GIT_OPTIONAL_LOCKS $*" >> "{log}"\n'
        f'exec "{real}" "$@"\n'
    )
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    monkeypatch.delenv("GIT_OPTIONAL_LOCKS", raising=False)
    git_revision()
    calls = log.read_text().splitlines()
    assert any(" status " in call for call in calls), calls
    for call in calls:
        assert call.startswith("GIT_OPTIONAL_LOCKS=0 --no-optional-locks "), call


ALL_FAIL = """\
name: all-fail
task: {task}
kind: online
trials: 2
seed: 7
online: {{episodes: 3}}
conditions:
  A:
"""


def test_an_experiment_whose_every_episode_fails_exits_1_saying_why(tmp_path):
    import yaml

    spec = yaml.safe_load(TASK.read_text())
    spec["environment"].update(plugin="flaky-simulated", fail_every=1)
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump(spec))
    path = tmp_path / "exp.yaml"
    path.write_text(ALL_FAIL.format(task=task))
    plugins = TASK.parent / "learn_plugins.py"
    argv = ["experiment", str(path), "--out", str(tmp_path / "out"), "-q", "--no-plot"]
    out = CliRunner().invoke(app, [*argv, "--workers", "1", "--plugins", str(plugins)])
    assert out.exit_code == 1, out.output
    assert "warning: condition 'A': every episode of its trials failed (the first: " in out.output
    assert "simulated breakdown in episode seed" in out.output
    assert "error: every episode of every trial failed" in out.output
