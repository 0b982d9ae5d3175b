"""Hostile command-line arguments: every one ends in a clear error naming the argument or
the path, exit code 1 or 2, and no traceback."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tddp.cli import app
from tddp.cli.common import MAX_EPISODES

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
    """``-n`` at its maximum with an environment failing every episode: three episodes run
    and the run stops at --max-failures, within 3 GB."""
    spec = yaml.safe_load(LEARN.read_text())
    spec["environment"].update(plugin="flaky-simulated", fail_every=1)
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump(spec))
    args = ["learn", str(task), "-n", str(MAX_EPISODES), "--db", str(tmp_path / "e.sqlite"), "-q"]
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


# -- numbers beyond any float, counts and ranges beyond any run ------------------------


@pytest.mark.parametrize(
    ("state", "message"),
    [
        ('{"p": ' + "9" * 5000 + "}", "--state holds an integer of more than 4300 digits"),
        ('{"p": ' + str(2**1100) + "}", "--state: 'p' is an integer of 332 digits"),
        ("[" + str(-(2**1100)) + "]", "--state: 0 is an integer of 332 digits"),
        ('{"p": 1e999}', "--state: 'p' must be finite"),
    ],
)
def test_plan_refuses_numbers_beyond_any_float_in_one_line(state, message):
    out = clean(plan("--state", state))
    assert message in out
    assert len(out.strip().splitlines()) == 1, out


def test_observed_numbers_beyond_any_float_are_refused():
    observed = '{"middle": {"q": ' + str(2**1100) + "}}"
    args = ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}', "--observed", observed]
    assert "--observed['middle']: 'q' is an integer of 332 digits" in clean(
        runner.invoke(app, args)
    )


@pytest.mark.parametrize("count", [str(2**63), str(MAX_EPISODES + 1)])
def test_episode_counts_beyond_the_maximum_are_usage_errors(tmp_path, count):
    """Refused before any episode runs (they used to run until killed: here every
    episode fails, so that the old behaviour ends at --max-failures instead of never)."""
    spec = yaml.safe_load(LEARN.read_text())
    spec["environment"].update(plugin="flaky-simulated", fail_every=1)
    task = tmp_path / "task.yaml"
    task.write_text(yaml.safe_dump(spec))
    db = tmp_path / "e.sqlite"
    argv = ["learn", str(task), "-n", count, "--db", str(db), "-q", "--max-failures", "1"]
    learn = runner.invoke(app, [*argv, "--plugins", str(PLUGINS)])
    assert "1000000" in clean(learn, code=2)
    assert not db.exists()
    code = "import sys; from tddp.cli import main; sys.argv = ['tddp', *sys.argv[1:]]; main()"
    suite = ["suite", "run", "pouring", "st5", "-n", count, "--out", str(tmp_path / "s")]
    done = subprocess.run(  # the time limit ends the old behaviour, an endless suite run
        [sys.executable, "-c", code, *suite], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2 and "1000000" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "s").exists()


def _collection(root: Path, trials=(0, 1, 2)) -> Path:
    """A collection of on-line trials of two conditions (as `tddp experiment --collect`)."""
    root.mkdir(exist_ok=True)
    (root / "experiment.yaml").write_text("conditions:\n  Base:\n  Other:\n")
    for condition in ("Base", "Other"):
        for trial in trials:
            path = root / "trials" / condition / str(trial) / "result.json"
            path.parent.mkdir(parents=True)
            episodes = [{"index": i, "status": "done", "reward": 0.1 * trial} for i in range(10)]
            result = {"kind": "online", "condition": condition, "trial": trial, "git": "abc"}
            path.write_text(json.dumps({**result, "episodes": episodes}))
    return root


def test_compare_tests_huge_trial_ranges_against_the_trials_there(tmp_path):
    """Expanded into a list, 0-99999999999 is 800 GB: the range is tested, not built."""
    folder = _collection(tmp_path, trials=(0, 1, 5))
    out = runner.invoke(app, ["compare", str(folder), "--trials", "0-99999999999", "--markdown"])
    assert out.exit_code == 0, out.output
    assert "| Base | 3 |" in out.output
    some = runner.invoke(app, ["compare", str(folder), "--trials", "1-3,5", "--markdown"])
    assert "| Base | 2 |" in some.output, some.output
    none = runner.invoke(app, ["compare", str(folder), "--trials", "6-99999999999"])
    assert "no complete trial" in clean(none)
    empty = runner.invoke(app, ["compare", str(folder), "--trials", "5-1"])
    assert "the range 5-1 is empty" in clean(empty)
    huge = runner.invoke(app, ["compare", str(folder), "--trials", "0-" + "9" * 5000])
    assert "--trials must be all or numbers and ranges" in clean(huge)


def test_plot_draws_the_trials_a_huge_range_names(tmp_path, monkeypatch):
    import tddp.experiments

    folder = _collection(tmp_path, trials=(0, 2))
    asked = {}

    def plot_results(directory, out=None, surface=None):
        asked.update(surface)
        return []

    monkeypatch.setattr(tddp.experiments, "plot_results", plot_results)
    args = ["plot", str(folder), "--stage", "s", "--x", "a", "--y", "b"]
    clean(runner.invoke(app, [*args, "--trials", "1-999999999999,0"]), code=0)
    assert asked["trials"] == [2, 0]
    assert "no complete trial" in clean(runner.invoke(app, [*args, "--trials", "3-999999999999"]))


# -- special files: refused in one line, never read (a FIFO would block forever) -------


@pytest.fixture
def fifos():
    """Makes named pipes; a watchdog opens their writing ends after 30 s, so that a
    command that blocks on one (the old behaviour) fails its test instead of hanging."""
    made: list[Path] = []
    stop = threading.Event()

    def unblock() -> None:
        if stop.wait(30):
            return
        while not stop.is_set():
            for path in list(made):
                try:
                    os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
                except OSError:  # no reader (yet)
                    pass
            time.sleep(0.1)

    def make(path: Path) -> Path:
        os.mkfifo(path)
        made.append(path)
        return path

    watchdog = threading.Thread(target=unblock, daemon=True)
    watchdog.start()
    yield make
    stop.set()
    watchdog.join()


@pytest.fixture
def fifo(tmp_path, fifos):
    return fifos(tmp_path / "pipe.yaml")


def test_task_and_experiment_files_that_are_fifos_are_refused(fifo, tmp_path):
    commands = [
        ["validate", str(fifo)],
        ["plan", str(fifo), "-s", "start", "--state", "[0.1]"],
        ["learn", str(fifo), "-n", "1", "--db", str(tmp_path / "e.sqlite")],
        ["experiment", str(fifo), "--check"],
    ]
    for argv in commands:
        out = clean(runner.invoke(app, argv))
        assert f"{fifo}: is a named pipe (FIFO)" in out, (argv, out)


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/null", "/proc/self/status"])
def test_task_files_that_are_devices_or_proc_files_are_refused(path):
    out = clean(runner.invoke(app, ["validate", path]))
    assert out.startswith(f"{path}: is ") and "must be a regular file" in out


@pytest.mark.parametrize("what", ["fifo", "device", "deep", "deep-object", "shallow-deep"])
@pytest.mark.parametrize("command", ["compare", "plot"])
def test_a_results_folder_with_special_or_deep_json_is_refused(tmp_path, fifos, what, command):
    folder = _collection(tmp_path / "c")
    if command == "plot":  # plot reads experiment.json and the trials' results
        (folder / "experiment.json").write_text(
            json.dumps({"name": "c", "kind": "online", "conditions": [
                {"name": "Base", "folder": "Base"}, {"name": "Other", "folder": "Other"}]})
        )  # fmt: skip
    target = folder / "trials" / "Other" / "1" / "result.json"
    target.unlink()
    if what == "fifo":
        fifos(target)
    elif what == "device":
        target.symlink_to("/dev/null")  # not /dev/zero: reading it fills memory
    elif what == "deep":
        target.write_text("[" * 100_000 + "]" * 100_000)
    elif what == "deep-object":
        target.write_text('{"a":' * 5000 + "1" + "}" * 5000)
    else:  # deeper than task files may be, well within Python's recursion limit
        target.write_text("[" * 100 + "]" * 100)
    out = clean(runner.invoke(app, [command, str(folder)]))
    expected = {"fifo": "is a named pipe (FIFO)", "device": "is a device"}.get(
        what, "nested more than 64 levels deep"
    )
    assert f"{target}: {expected}" in out, out
    assert len(out.strip().splitlines()) == 1, out


# -- optional extras: one line naming the extra -----------------------------------------


MISSING = """
import sys
for name in sys.argv[1].split(","):
    sys.modules[name] = None  # as if the extra were not installed
from tddp.cli import main
sys.argv = ["tddp", *sys.argv[2:]]
main()
"""


@pytest.mark.parametrize(
    ("modules", "executor", "extra"), [("distributed", "dask", "dask"), ("ray", "ray", "ray")]
)
def test_a_missing_executor_extra_is_one_line_naming_it(tmp_path, modules, executor, extra):
    online = ROOT / "tests" / "experiments" / "data" / "online.yaml"
    argv = ["experiment", str(online), "--out", str(tmp_path / "out"), "-q", "--no-plot"]
    done = subprocess.run(
        [sys.executable, "-c", MISSING, modules, *argv, "--executor", executor],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "TDDP_REPRODUCIBLE": "0"},  # no re-exec: sys.modules must hold
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Traceback" not in done.stderr and "─" not in done.stderr, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"error: the {executor!r} executor needs {'dask.distributed' if extra == 'dask' else 'ray'}"
        f', which is not installed; install it with: pip install "tddp[{extra}]"'
    ]


def test_a_missing_gymnasium_names_its_extra():
    code = "import sys; sys.modules['gymnasium'] = None; import tddp.gymnasium_env"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last == (
        "tddp.core.errors.MissingExtra: tddp.gymnasium_env needs gymnasium, which is not "
        'installed; install it with: pip install "tddp[gymnasium]"'
    )
    assert "ModuleNotFoundError" not in done.stderr


def test_python_warnings_are_one_line_each(tmp_path, monkeypatch):
    import warnings

    import tddp.experiments

    def plot_results(directory, out=None, surface=None):
        warnings.warn(
            "Tight layout not applied. tight_layout cannot make Axes\n  small", stacklevel=1
        )
        return []

    monkeypatch.setattr(tddp.experiments, "plot_results", plot_results)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        out = runner.invoke(app, ["plot", str(tmp_path)])
    assert out.exit_code == 0, out.output
    assert out.output.strip().splitlines() == [
        "warning: Tight layout not applied. tight_layout cannot make Axes small"
    ]
