"""The ``numbers`` and ``paths`` families of bench/fuzz.py: what a user can type.

- ``numbers``: every number a user can type — CLI options (``learn -n``, ``--seed``,
  ``--max-failures``, ``compare --episodes`` / ``--reach`` / ``--reach-window`` /
  ``--trials``, ``plot --trials``, ``experiment --workers``), JSON states (``plan
  --state`` / ``--observed``) and the numbers of task and experiment files — replaced by
  a hostile spelling: huge integers (5000 digits, 2**63, 2**1100), ``1e999``, ``-0``,
  NaN in every spelling (nan, NaN, .nan, .NaN, NAN, -nan), infinities, and lists of
  10⁶ elements.
- ``paths``: every path a command reads — task files, experiment files, databases
  (``export``, ``plan --db``, ``learn --warm-start``), results folders (``plot``,
  ``compare``) and the files inside them — replaced by a named pipe (FIFO), a
  directory, a device (/dev/null, /dev/zero: read side only, never an output) or a /proc
  file, and results folders whose result.json is deeply nested, huge or a special file.

Each case is ``(label, [argv, ...], guarded path or None, database to check or None)``
like those of bench/fuzz_commands.py. A FIFO without a writer blocks a reader forever,
so a command that opens one as a regular file hangs: the fuzzer's per-command time
limit turns that into ``over-limit``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LEARN = ROOT / "tests/data/learn-task.yaml"
TOY = ROOT / "examples/tasks/toy-chain.yaml"
ONLINE = ROOT / "tests/experiments/data/online.yaml"
TASK_FILES = [LEARN, TOY, ROOT / "examples/tutorial-1/slide.yaml", ROOT / "tasks/pouring/st5.yaml"]
EXPERIMENT_FILES = [ONLINE, ROOT / "tests/experiments/data/offline.yaml",
                    ROOT / "examples/tutorial-4/compare.yaml"]  # fmt: skip

BIG = "9" * 5000
# Spellings of a number on a command line (typed as text) ...
TYPED = [BIG, "-" + BIG, str(2**63), str(2**64), str(2**1100), "1e999", "-1e999", "-0",
         "-0.0", "nan", "NaN", ".nan", ".NaN", "NAN", "-nan", "inf", "-inf", "Infinity",
         "1e308", "0", "0x10", "1_000"]  # fmt: skip
# ... in JSON (Python's json reads NaN, Infinity and huge integers and exponents) ...
JSON_NUMBERS = [BIG, "-" + BIG, str(2**1100), str(2**63), "1e999", "-1e999", "-0", "-0.0",
                "NaN", "-NaN", "Infinity", "-Infinity", "nan", ".nan", "1e-999"]  # fmt: skip
# ... and in YAML (.nan and .inf are floats there; nan, -nan and 1e999 are strings, which
# a lax float field would still turn into numbers).
YAML_NUMBERS = [BIG, "-" + BIG, str(2**1100), str(2**63), "1e999", "1.0e999", "-1.0e999",
                "-0", "-0.0", "nan", "NaN", ".nan", ".NaN", ".NAN", "NAN", "-nan", "-.nan",
                ".inf", "-.inf", "'nan'", "'1e999'"]  # fmt: skip
MILLION = 1_000_000
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.])")
# Numeric task fields the bundled files leave at their defaults.
INSERTED = ["evaluation:\n  kind: ucb\n  f_ucb: {}\n", "best_reward: {}\n",
            "evaluation:\n  f_ucb: {}\n"]  # fmt: skip


def pick(rng, items):
    return items[int(rng.integers(len(items)))]


def _million(rng) -> str:
    """A JSON list of 10⁶ numbers (about 4 MB of text)."""
    return "[" + ",".join([pick(rng, ["0", "0.1", "1e999", "NaN"])] * MILLION) + "]"


def _number_in_text(text: str, rng, spellings: list[str]) -> str:
    """``text`` with one of its numbers replaced by a hostile spelling."""
    found = list(NUMBER.finditer(text))
    if not found:
        return text
    match = pick(rng, found)
    return text[: match.start()] + pick(rng, spellings) + text[match.end() :]


def _absolute(text: str, source: Path) -> str:
    """An experiment file's ``task:`` paths made absolute, so a copy elsewhere finds them."""

    def absolute(match):
        return f"{match.group(1)}{(source.parent / match.group(2)).resolve()}"

    return re.sub(r"(?m)^(\s*task:\s*)(\S+\.yaml)\s*$", absolute, text)


def numbers_case(rng, i: int, work: Path, bases: dict[str, Path]):
    """One number case in ``work``: (label, argv list, guarded path, database or None)."""
    kind = pick(rng, ["option", "option", "state", "state", "task", "task", "task",
                      "experiment", "experiment", "million"])  # fmt: skip
    db = work / "e.sqlite"
    results = _results_copy(bases, work)
    if kind == "option":
        n = pick(rng, TYPED)
        argv = pick(
            rng,
            [["learn", str(TOY), "-n", n, "--db", str(db), "-q"],
             ["learn", str(TOY), "-n", "1", "--db", str(db), "-q", "--seed", n],
             ["learn", str(TOY), "-n", "1", "--db", str(db), "-q", "--max-failures", n],
             ["plan", str(TOY), "-s", "start", "--state", "[0.1]", "--seed", n],
             ["compare", str(results), "--episodes", f"1-{n}"],
             ["compare", str(results), "--episodes", f"{n}-{n}"],
             ["compare", str(results), "--reach", n],
             ["compare", str(results), "--reach", "0", "--reach-window", n],
             ["compare", str(results), "--trials", f"0-{n}"],
             ["compare", str(results), "--trials", n],
             ["plot", str(results), "--stage", "start", "--x", "p", "--y", "u",
              "--trials", f"0-{n}"],
             ["experiment", str(ONLINE), "--check", "--workers", n]],
        )  # fmt: skip
        return f"numbers:option:{argv[0]}", [argv], None, None
    if kind in ("state", "million"):
        if kind == "million":
            value = _million(rng)
            state = pick(rng, [value, '{"p": ' + value + "}"])
        else:
            state = pick(rng, ['{"p": %s}', "[%s]", '{"p": 0.1, "q": %s}']) % pick(
                rng, JSON_NUMBERS
            )
        argv = pick(
            rng,
            [["plan", str(TOY), "-s", "start", "--state", state],
             ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}', "--observed",
              '{"middle": ' + state + "}"]],
        )  # fmt: skip
        return f"numbers:{kind}:{argv[0]}", [argv], None, None
    if kind == "task":
        source = pick(rng, TASK_FILES)
        text = source.read_text()
        if rng.random() < 0.3:
            text += pick(rng, INSERTED).format(pick(rng, YAML_NUMBERS))
        else:
            text = _number_in_text(text, rng, YAML_NUMBERS)
        task = work / "task.yaml"
        task.write_text(text)
        commands = [["validate", str(task)]]
        if "simulated" in text:
            commands.append(["learn", str(task), "-n", "2", "--db", str(db), "-q"])
        return f"numbers:task:{source.name}", commands, None, db
    source = pick(rng, EXPERIMENT_FILES)
    text = _number_in_text(_absolute(source.read_text(), source), rng, YAML_NUMBERS)
    experiment = work / "experiment.yaml"
    experiment.write_text(text)
    argv = ["experiment", str(experiment), "--check"]
    return f"numbers:experiment:{source.name}", [argv], None, None


# Special files a reader may be given. Devices are only ever read: no case names one as
# an output, a database that is written, or a results folder that is written.
DEVICES = ["/dev/null", "/dev/zero"]
PROC = ["/proc/self/status", "/proc/self/maps", "/proc/self/mem", "/proc/self/fd/0", "/proc"]


def _special(rng, work: Path, device: bool) -> tuple[str, str]:
    """(kind, path) of a special file: a FIFO, a directory, a device or a /proc file."""
    kinds = ["fifo", "fifo", "directory", "proc"] + (["device"] if device else [])
    kind = pick(rng, kinds)
    if kind == "fifo":
        path = work / "pipe"
        if not path.exists():
            os.mkfifo(path)
        return kind, str(path)
    if kind == "directory":
        path = work / "folder.yaml"
        path.mkdir(exist_ok=True)
        return kind, str(path)
    return kind, pick(rng, DEVICES if kind == "device" else PROC)


def _deep_json(rng) -> str:
    depth = int(pick(rng, [1000, 10_000, 100_000, 1_000_000]))
    return pick(rng, ["[" * depth + "]" * depth, '{"a":' * depth + "1" + "}" * depth])


def paths_case(rng, i: int, work: Path, bases: dict[str, Path]):
    """One path case in ``work``: (label, argv list, guarded path, None)."""
    kind = pick(rng, ["task", "task", "experiment", "database", "results", "results",
                      "inside", "inside", "inside", "address"])  # fmt: skip
    db = work / "e.sqlite"
    if kind == "address":  # a scheduler address where nothing listens (loopback only; not
        # ray, which swaps a loopback address for the node's own)
        argv = ["experiment", str(ONLINE), "--out", str(work / "out"), "-q", "--no-plot",
                "--executor", "dask", "--address", "tcp://127.0.0.1:1"]  # fmt: skip
        return "paths:address:dask", [argv], None, None
    if kind == "task":
        special, path = _special(rng, work, device=True)
        argv = pick(
            rng,
            [["validate", path],
             ["plan", path, "-s", "start", "--state", "[0.1]"],
             ["learn", path, "-n", "1", "--db", str(db), "-q"]],
        )  # fmt: skip
        return f"paths:task:{special}:{argv[0]}", [argv], None, None
    if kind == "experiment":
        special, path = _special(rng, work, device=True)
        argv = pick(rng, [["experiment", path, "--check"],
                          ["experiment", path, "--out", str(work / "out"), "-q"]])  # fmt: skip
        return f"paths:experiment:{special}", [argv], None, None
    if kind == "database":  # read-side database paths (no device: a database is opened)
        special, path = _special(rng, work, device=False)
        argv = pick(
            rng,
            [["export", path, "--json", str(work / "o.json")],
             ["plan", str(TOY), "-s", "start", "--state", "[0.1]", "--db", path],
             ["learn", str(TOY), "-n", "1", "--db", str(db), "-q", "--warm-start", path]],
        )  # fmt: skip
        return f"paths:database:{special}:{argv[0]}", [argv], None, None
    if kind == "results":
        special, path = _special(rng, work, device=True)
        argv = pick(rng, [["compare", path], ["plot", path, "--out", str(work / "figures")]])
        return f"paths:results:{special}:{argv[0]}", [argv], None, None
    # A results folder whose files are special, deeply nested or huge.
    results = _results_copy(bases, work)
    trials = sorted(results.glob("trials/*/*/result.json"))
    target = pick(rng, trials + [results / "experiment.json"] * 2)
    how = pick(rng, ["fifo", "device", "directory", "proc", "deep", "deep", "huge"])
    target.unlink()
    if how == "fifo":
        os.mkfifo(target)
    elif how == "device":
        target.symlink_to(pick(rng, DEVICES))
    elif how == "proc":
        target.symlink_to(pick(rng, PROC))
    elif how == "directory":
        target.mkdir()
    elif how == "deep":
        target.write_text(_deep_json(rng))
    else:  # a list of 10⁶ numbers, or a 20 MB string
        target.write_text(pick(rng, [_million(rng), '"' + "x" * 20_000_000 + '"']))
    argv = pick(rng, [["compare", str(results)], ["plot", str(results), "--out",
                                                  str(work / "figures")]])  # fmt: skip
    return f"paths:inside:{target.name}:{how}:{argv[0]}", [argv], None, None


def _results_copy(bases: dict[str, Path], work: Path) -> Path:
    target = work / "results"
    if not target.exists():
        shutil.copytree(bases["results"], target, symlinks=True)
    return target


def results(scratch: Path) -> Path:
    """A real results folder (tests/experiments/data/online.yaml), run once."""
    out = scratch / "results"
    subprocess.run(
        [sys.executable, "-m", "tddp", "experiment", str(ONLINE), "--out", str(out), "-q",
         "--no-plot", "--workers", "1"],
        check=True, capture_output=True,
    )  # fmt: skip
    for path in out.glob("trials/*/*/result.json"):  # keep the folder small to copy
        json.loads(path.read_text())
    return out
