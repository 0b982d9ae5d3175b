"""The command-line and runtime families of bench/fuzz.py.

- ``cli``: hostile arguments (``plan --state`` / ``--observed`` JSON, seeds, episode
  counts, output paths that are directories, files or malformed results folders, another
  task's database) and damaged databases (a hostile value in any column, a flipped
  byte, a truncated file, a rollback-journal file) given to ``learn``, ``plan --db`` and
  ``export``. A refused command on a database must leave its bytes unchanged
  (``touched`` counts those that did not).
- ``runtime``: a task whose function model, reward, planner or environment plugin
  raises or returns None, a scalar, a string, the wrong shape or NaN, from some call
  on; ``tddp learn`` must finish (failed episodes recorded) or stop at ``--max-failures``
  with a message, and leave a consistent database (``inconsistent`` counts those whose
  integrity check fails or that keep a ``running`` episode or a ``done`` one without a
  reward).

Each case is ``(label, [argv, ...], guarded path or None, database to check or None)``;
the commands run one after the other in the case's folder.
"""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
LEARN = ROOT / "tests/data/learn-task.yaml"
TOY = ROOT / "examples/tasks/toy-chain.yaml"
ONLINE = ROOT / "tests/experiments/data/online.yaml"
FLAKY = ROOT / "tests/data/learn_plugins.py"

JSON_VALUES = [
    None, True, 0, -1, 1e308, "x", "", [], {}, [0.1], [[0.1]], {"p": 0.1}, {"p": None},
    {"p": "0.1"}, {"p": [0.1]}, {"p": {"q": 1}}, {"p": True}, {"q": 0.1}, {"p": 0.1, "q": 2},
    [0.1, 0.2], {"": 1}, {"p": 2**70},
]  # fmt: skip
JSON_TEXTS = ['{"p": NaN}', '{"p": Infinity}', '{"p": -Infinity}', '{"p": 1e999}',
              "[" * 30000 + "]" * 30000, '{"p": ' * 5000 + "1" + "}" * 5000, "{p: 1}", "",
              "\x00", '{"p": 0.1', "nul"]  # fmt: skip
INTS = ["-1", "-0", "0", "1", str(2**63), str(2**64), str(-(2**70)), "1e12", "0.5", "x", ""]
COLUMNS = [("episodes", "total_reward"), ("episodes", "seed"), ("episodes", "started"),
           ("episodes", "ended"), ("episodes", "episode_index"), ("episodes", "reason"),
           ("episodes", "task_hash"), ("observations", "state"), ("observations", "state_dim"),
           ("observations", "action"), ("observations", "action_dim"),
           ("observations", "reward"), ("observations", "stage"), ("plans", "value"),
           ("plans", "seconds"), ("plans", "iterations"), ("plans", "planner"),
           ("states", "data"), ("meta", "value")]  # fmt: skip
SQL_VALUES = ["'text'", "x'00ff'", "x'504b0304deadbeef'", "NULL", "-1", "9e999", "-9e999",
              "0", "4611686018427387904", "''", "x''", "'1.5'"]  # fmt: skip


def pick(rng, items):
    return items[int(rng.integers(len(items)))]


def _json_text(rng) -> str:
    if rng.random() < 0.3:
        return pick(rng, JSON_TEXTS)
    return json.dumps(pick(rng, JSON_VALUES))


def _copy(source: Path, target: Path) -> Path:
    src, dst = sqlite3.connect(source), sqlite3.connect(target)
    src.backup(dst)
    src.close()
    dst.close()
    return target


def _damage(rng, path: Path) -> str:
    """Damage ``path`` in place one way; what was done."""
    how = pick(rng, ["column", "column", "column", "flip", "truncate", "journal"])
    if how in ("column", "journal"):
        table, column = pick(rng, COLUMNS)
        value = pick(rng, SQL_VALUES)
        connection = sqlite3.connect(path)
        try:
            if how == "journal":
                connection.execute("PRAGMA journal_mode = DELETE")
            where = "" if rng.random() < 0.5 else " WHERE rowid = (SELECT max(rowid) FROM t)"
            sql = f"UPDATE {table} SET {column} = {value}" + where.replace("t)", f"{table})")
            connection.execute(sql)
            connection.commit()
        except sqlite3.Error:
            pass  # a constraint kept the value out
        finally:
            connection.close()
        return f"{how}:{table}.{column}={value}"
    data = bytearray(path.read_bytes())
    if how == "flip":
        at = int(rng.integers(100, len(data)))
        data[at] ^= 1 << int(rng.integers(8))
        path.write_bytes(bytes(data))
        return f"flip:{at}"
    size = int(rng.integers(1, len(data)))
    path.write_bytes(bytes(data[:size]))
    return f"truncate:{size}"


def cli_case(rng, i: int, work: Path, bases: dict[str, Path]):
    """One command-line case in ``work``: (label, argv list, guarded path, None)."""
    kind = pick(rng, ["state", "observed", "seed", "episodes", "outputs", "damaged",
                      "damaged", "damaged", "other-task"])  # fmt: skip
    db = work / "e.sqlite"
    if kind == "state":
        return kind, [["plan", str(TOY), "-s", "start", "--state", _json_text(rng)]], None, None
    if kind == "observed":
        argv = ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}', "--observed"]
        return kind, [[*argv, _json_text(rng)]], None, None
    if kind == "seed":
        command = pick(rng, ["plan", "learn"])
        if command == "plan":
            argv = ["plan", str(TOY), "-s", "start", "--state", "[0.1]"]
        else:
            argv = ["learn", str(TOY), "-n", "1", "--db", str(db), "-q"]
        return kind, [[*argv, "--seed", pick(rng, INTS)]], None, None
    if kind == "episodes":
        # Counts a run finishes in seconds or refuses (beyond 10**6 episodes: refused).
        n = pick(rng, ["-1", "-0", "0", "1", "1e12", "0.5", "x", "", str(-(2**70)), str(10**12),
                       str(2**63), str(10**6)])  # fmt: skip
        if n == str(10**6):  # only lazily affordable: every episode fails, the limit stops it
            task = work / "flaky.yaml"
            spec = yaml.safe_load(LEARN.read_text())
            spec["environment"].update(plugin="flaky-simulated", fail_every=1)
            task.write_text(yaml.safe_dump(spec))
            argv = ["learn", str(task), "-n", n, "--db", str(db), "-q", "--plugins", str(FLAKY),
                    "--max-failures", "3"]  # fmt: skip
        else:
            argv = ["learn", str(TOY), "-n", n, "--db", str(db), "-q"]
        return kind, [argv], None, None
    if kind == "outputs":
        (work / "dir").mkdir()
        (work / "file").write_text("mine")
        (work / "bad").mkdir()
        (work / "bad" / "experiment.json").write_text(
            pick(rng, ["{bad", "[1]", '{"conditions": 3}', '{"conditions": [{"name": 1}]}',
                       "\x00", '{"conditions": [{"name": "a", "folder": "../../x"}]}'])
        )  # fmt: skip
        target = str(work / pick(rng, ["dir", "file", "file/x", "bad"]))
        blocked = str(work / pick(rng, ["file", "file/x"]))  # runs that would otherwise run
        _copy(bases["toy"], db)
        argv = pick(
            rng,
            [["export", str(db), "--json", target], ["export", str(db), "--csv", target],
             ["plot", target], ["new-task", "demo", "--dir", target],
             ["suite", "run", "pouring", "st5", "--out", blocked, "-n", "1"],
             ["experiment", str(ONLINE), "--out", blocked, "-q", "--no-plot"]],
        )  # fmt: skip
        return f"outputs:{argv[0]}", [argv], db, None
    if kind == "other-task":
        _copy(bases["toy"], db)
        argv = ["plan", str(LEARN), "-s", "start", "--state", "[0.1]", "--db", str(db)]
        return kind, [argv], db, None
    _copy(bases["gd"], db)
    what = _damage(rng, db)
    argv = pick(
        rng,
        [["learn", str(bases["gd-task"]), "-n", "6", "--db", str(db), "-q"],
         ["plan", str(bases["gd-task"]), "-s", "start", "--state", "[0.1]", "--db", str(db)],
         ["export", str(db), "--json", str(work / "out.json")],
         ["export", str(db), "--csv", str(work / "csv")]],
    )  # fmt: skip
    return f"damaged:{argv[0]}:{what}", [argv], db, None


RUNTIME_PLUGINS = '''
"""Faulty plugins of one runtime fuzz case: {kind} does {fault!r} from call {after} on."""
import numpy as np
import tddp
from tddp.plugins.environments.simulated import SimulatedEnvironment

KIND, FAULT, AFTER = {kind!r}, {fault!r}, {after}
CALLS = {{"n": 0}}


def spoil(good):
    CALLS["n"] += 1
    if CALLS["n"] <= AFTER:
        return good
    if FAULT == "raise":
        raise RuntimeError("the plugin broke")
    if FAULT == "nan":
        if isinstance(good, dict):
            return {{k: np.full_like(np.asarray(v, float), np.nan) for k, v in good.items()}}
        return np.full_like(np.asarray(good, float), np.nan)
    return {{"none": None, "scalar": 1.5, "string": "oops", "shape": np.zeros((3, 7)),
            "list": [[1, 2], [3]], "inf": np.inf}}[FAULT]


@tddp.function_model("fuzz-model")
def fuzz_model(x, a):
    good = 0.5 * x + a
    return spoil(good) if KIND == "model" else good


@tddp.function_reward("fuzz-reward")
def fuzz_reward(x):
    good = -((x[:, 0] - 0.3) ** 2)
    return spoil(good) if KIND == "reward" else good


@tddp.planner("fuzz-planner")
class FuzzPlanner(tddp.Planner):
    def plan(self, problem, database, rng):
        candidates = problem.random(rng, 4)
        result = problem.evaluate(candidates, gradient=False)
        good = problem.to_plan(candidates[0], result.value[0], planner="fuzz-planner")
        return spoil(good) if KIND == "planner" else good

    def state(self):
        return spoil({{"x": np.zeros(2)}}) if KIND == "planner-state" else {{"x": np.zeros(2)}}


@tddp.environment("fuzz-environment")
class FuzzEnvironment(SimulatedEnvironment):
    def reset(self, seed):
        good = super().reset(seed)
        return spoil(good) if KIND == "reset" else good

    def step(self, stage, action):
        good = super().step(stage, action)
        return spoil(good) if KIND == "step" else good
'''

RUNTIME_TASK = {
    "name": "fuzz-runtime",
    "stages": {
        "start": {"state": {"p": [-1.0, 1.0]}, "action": {"u": [-1.0, 1.0]}},
        "end": {"state": {"r": None}, "reward": {"plugin": "fuzz-reward"}},
    },
    "processes": [{"from": ["start"], "to": "end", "model": {"plugin": "fuzz-model"}}],
    "planner": {"plugin": "fuzz-planner"},
    "environment": {
        "plugin": "fuzz-environment",
        "truth": {"end": {"plugin": "linear", "A": [[0.5]], "B": [[1.0]]}},
    },
}
KINDS = ["model", "reward", "planner", "planner-state", "reset", "step"]
FAULTS = ["raise", "none", "scalar", "string", "shape", "nan", "list", "inf"]


def runtime_case(rng, i: int, work: Path):
    """One runtime case in ``work``: (label, argv list, None, database to check)."""
    kind, fault = pick(rng, KINDS), pick(rng, FAULTS)
    after = int(rng.integers(0, 12))
    plugins = work / "fuzz_plugins.py"
    plugins.write_text(RUNTIME_PLUGINS.format(kind=kind, fault=fault, after=after))
    task = work / "task.yaml"
    task.write_text(yaml.safe_dump(RUNTIME_TASK))
    db = work / "e.sqlite"
    argv = ["learn", str(task), "-n", "8", "--db", str(db), "-q", "--plugins", str(plugins),
            "--max-failures", str(int(rng.integers(2, 6)))]  # fmt: skip
    return f"runtime:{kind}:{fault}:{after}", [argv], None, db


def consistent(db: Path) -> bool:
    """Integrity ok, no ``running`` episode left, every ``done`` one with a finite reward."""
    if not db.exists():
        return True
    connection = sqlite3.connect(db)
    try:
        if connection.execute("PRAGMA integrity_check").fetchall() != [("ok",)]:
            return False
        rows = connection.execute("SELECT status, total_reward FROM episodes").fetchall()
    finally:
        connection.close()
    return all(
        status in ("done", "failed")
        and (status != "done" or (isinstance(total, float | int) and math.isfinite(total)))
        for status, total in rows
    )


def bases(scratch: Path) -> dict[str, Path]:
    """The databases the damaged and output cases start from, learned once."""
    import tddp

    spec = yaml.safe_load(LEARN.read_text())
    spec["planner"] = {"plugin": "gd"}
    gd_task = scratch / "gd-task.yaml"
    gd_task.write_text(yaml.safe_dump(spec))
    out = {"gd-task": gd_task, "gd": scratch / "gd.sqlite", "toy": scratch / "toy.sqlite"}
    tddp.learn(tddp.load_task(gd_task), 4, out["gd"], progress=False)
    tddp.learn(tddp.load_task(TOY), 2, out["toy"], progress=False)
    return out
