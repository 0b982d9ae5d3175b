"""Fuzzing task and experiment files, command lines, databases and plugins: every case
must end in a valid result or a clean, located refusal — never a traceback — within 20 s
and 3 GB.

    python bench/fuzz.py --tasks 1000 --experiments 200 --cli 300 --runtime 100 \
        --numbers 300 --paths 150 --seed 0

Families (mutations drawn from ``--seed``):

- ``task``: the bundled task files (tests/data, examples, the pouring tasks) mutated in
  their YAML text (alias bombs, recursive aliases, deep nesting, control characters, NUL
  bytes, huge names, truncation, flipped characters) or in their structure (hostile
  values — ±inf, NaN, ±1e308, 1e12, huge strings, wrong types — at any field, cycles,
  dense graphs, huge stages, undefined stages in ``environment.initial`` / ``noise``,
  renamed stages). Each runs ``tddp validate FILE``; a task that validates and has a
  ``simulated`` environment then runs ``tddp learn FILE -n 2``, so values that validate
  and crash later are found too.
- ``experiment``: the bundled experiment files mutated the same ways plus hostile names,
  trial counts, ``offline.random_planner`` blocks, condition task paths (NUL bytes),
  executor addresses and condition overrides; each runs ``tddp experiment FILE --check``.
- ``cli`` and ``runtime``: hostile arguments, output paths and damaged databases, and
  faulty plugins during ``tddp learn`` (bench/fuzz_commands.py). A refused command must
  leave its database's bytes as they were, and a runtime case's database must stay
  consistent; column ``touched-or-inconsistent`` counts those that did not.
- ``numbers`` and ``paths`` (bench/fuzz_inputs.py): every number a user can type (CLI
  options, JSON states, task and experiment files) as huge integers, ``1e999``, ``-0``,
  NaN in every spelling and 10⁶-element lists; every path a command reads as a FIFO, a
  directory, a device (read side only) or a /proc file, and results folders holding
  deep, huge or special JSON files; a dead loopback cluster address.

Each case runs in a forked child (the parent imports tddp once) with ``RLIMIT_AS`` at
3 GB; the parent kills it at 20 s (``--seconds``: more on a loaded machine). Outcomes:
``valid`` (exit 0), ``refused`` (exit 1 or 2 with a message, no traceback),
``traceback``, ``over-limit`` (killed at the time limit, or a
``MemoryError`` at 3 GB) and ``signal`` (the child died of a signal). Non-clean cases are
kept under bench/results/NAME-cases/ for replay; the counts go to bench/results/NAME.json
(``--name``, default ``fuzz``).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import re
import resource
import shutil
import signal
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).parent))
import fuzz_commands  # noqa: E402
import fuzz_inputs  # noqa: E402
from _table import RESULTS, report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASKS = [
    ROOT / "tests/data/learn-task.yaml",
    ROOT / "examples/tasks/toy-chain.yaml",
    ROOT / "examples/tutorial-1/slide.yaml",
    ROOT / "tasks/pouring/st5.yaml",
    ROOT / "tasks/pouring/st3.yaml",
]
EXPERIMENTS = [
    ROOT / "tests/experiments/data/offline.yaml",
    ROOT / "tests/experiments/data/online.yaml",
    ROOT / "examples/tutorial-4/compare.yaml",
    ROOT / "tasks/pouring/experiments/fig7-quick.yaml",
    ROOT / "tasks/pouring/experiments/fig8-quick.yaml",
]
SECONDS = 20.0
MEMORY = 3 * 1024**3
LOCATED = re.compile(r"\.yaml(:\d+)?: ")

HOSTILE = [
    math.inf, -math.inf, math.nan, 1e308, -1e308, 1e12, 1e9, 0, -1, 0.5, 2**64, -(2**70),
    "", "x" * 5000, None, [], {}, [1, 2], [[1, 2], [3]], {"plugin": "os.system"},
    {"plugin": 7}, {"plugin": [1]}, True, "os.system", "\x1b[2J", "../../etc/passwd",
    "a\x00b", "1e12", [math.nan, 1.0], [-1e308, 1e308], [1.0, -1.0],
]  # fmt: skip


NUMBERS = [math.inf, -math.inf, math.nan, 1e308, -1e308, 1e100, 1e12, 1e6, 0, 0.0, -1, 1e-300,
           -1e-12, 2, 3, 100, 0.999999, 1e-8]  # fmt: skip


STRUCTURAL = ["leaf", "leaf", "numeric", "numeric", "numeric", "delete", "unknown", "cycle",
              "dense", "huge_stage", "initial", "noise", "rename", "planner", "bounds"]  # fmt: skip
EXPERIMENT_ONLY = ["name", "trials", "random_planner", "condition_task", "address", "override"]
TEXTUAL = ["bomb", "recursive", "deep", "control", "flip", "truncate", "huge_name",
           "duplicate", "indent", "nul", "tab"]  # fmt: skip


# -- mutations ----------------------------------------------------------------------


def pick(rng, items):
    """One of ``items`` as itself (``rng.choice`` would turn strings into numpy strings)."""
    return items[int(rng.integers(len(items)))]


def paths(node, prefix=()):
    """Every location in a parsed document (mappings and lists), leaves included."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from paths(value, prefix + (index,))


def get(node, path):
    for part in path:
        node = node[part]
    return node


def set_at(node, path, value):
    if not path:
        return value
    get(node, path[:-1])[path[-1]] = value
    return node


def stage_names(data):
    stages = data.get("stages") if isinstance(data, dict) else None
    return list(stages) if isinstance(stages, dict) else []


def structural(data, rng, experiment: bool):
    data = copy.deepcopy(data)
    kind = pick(rng, STRUCTURAL + (EXPERIMENT_ONLY if experiment else []))
    where = list(paths(data))
    task = data
    if experiment:  # most task mutations go into a condition's override
        task = {"stages": {"start": {"state": {"p": [-1, 1]}}, "end": {"state": {"r": None}}}}
    if kind == "leaf":
        path = where[rng.integers(len(where))]
        data = set_at(data, path, copy.deepcopy(HOSTILE[rng.integers(len(HOSTILE))]))
    elif kind == "numeric":  # a number where a number stands: often still valid
        numbers = [p for p in where if isinstance(get(data, p), (int, float))]
        numbers = [p for p in numbers if not isinstance(get(data, p), bool)]
        if numbers:
            value = pick(rng, NUMBERS)
            data = set_at(data, numbers[int(rng.integers(len(numbers)))], value)
    elif kind == "delete" and len(where) > 1:
        path = where[1 + rng.integers(len(where) - 1)]
        parent = get(data, path[:-1])
        del parent[path[-1]]
    elif kind == "unknown":
        maps = [p for p in where if isinstance(get(data, p), dict)]
        get(data, maps[rng.integers(len(maps))])["typo_" + str(rng.integers(99))] = 1
    elif kind in ("cycle", "dense", "huge_stage", "rename", "bounds", "initial", "noise"):
        target = task if experiment else data
        names = stage_names(target) or ["a"]
        if kind == "cycle":
            target.setdefault("processes", []).append(
                {"from": [names[-1]], "to": names[0], "model": {"plugin": "lwr"}}
            )
        elif kind == "dense":
            n = int(rng.integers(6, 18))
            target["stages"] = {f"s{i}": {"state": {"x": None}} for i in range(n)}
            target["processes"] = [
                {"from": [f"s{j}" for j in range(n) if j != i], "to": f"s{i}",
                 "model": {"plugin": "lwr"}}
                for i in range(n)
            ]  # fmt: skip
        elif kind == "huge_stage":
            dim = int(pick(rng, [999, 1001, 5000, 20_000]))
            target.setdefault("stages", {})[names[0]] = {
                "state": {f"d{i}": None for i in range(dim)}
            }
        elif kind == "rename":
            stages = target.get("stages")
            if isinstance(stages, dict) and stages:
                first = next(iter(stages))
                stages["renamed_" + str(first)] = stages.pop(first)
        elif kind == "bounds":
            value = [[-math.inf, 1.0], [-1e308, 1e308], [math.nan, 0.0], [1e101, 1e102]]
            stage = target.setdefault("stages", {}).setdefault(names[0], {"state": {}})
            if isinstance(stage, dict):
                key = pick(rng, ["state", "action"])
                stage[key] = {"p": value[rng.integers(len(value))]}
        else:
            env = target.setdefault("environment", {"plugin": "simulated"})
            if isinstance(env, dict):
                stage = pick(rng, names + ["nowhere", ""])
                env[kind] = {stage: {"p": 0.0}} if kind == "initial" else {stage: -1.0}
        if experiment:
            conditions = data.get("conditions") or {}
            if isinstance(conditions, dict) and conditions:
                name = next(iter(conditions))
                block = "environment" if kind in ("initial", "noise") else "override"
                conditions[name] = {block: target["environment"] if block == "environment"
                                    else {k: v for k, v in target.items()
                                          if k != "environment"}}  # fmt: skip
    elif kind == "planner":
        data["planner"] = pick(
            rng,
            [
                {"plugin": "random", "samples": float(pick(rng, [1e12, 1e6, 0, -3]))},
                {"plugin": "cma", "sigma": float(pick(rng, [math.inf, math.nan, 1e6, 0]))},
                {"plugin": "cma", "population": 10**9},
                {"plugin": "gd", "points": 10**9},
                {"plugin": "gd", "init_samples": 10**12},
            ],
        )
    elif kind == "name":
        data["name"] = pick(rng, ["../..", "/abs/path", "a\x00b", "n" * 100_000, "..", "~"])
    elif kind == "trials":
        data["trials"] = HOSTILE[rng.integers(len(HOSTILE))] if rng.random() < 0.5 else 10**9
    elif kind == "random_planner":
        data.setdefault("offline", {})
        if isinstance(data["offline"], dict):
            data["offline"]["random_planner"] = pick(
                rng, [{"plugin": "os.system"}, {"plugin": "random", "samples": 1e12}, "x", {}]
            )
    elif kind == "condition_task":
        conditions = data.get("conditions")
        if isinstance(conditions, dict) and conditions:
            value = pick(rng, ["a\x00b.yaml", "../" * 4000 + "t.yaml", "/dev/zero", "/etc"])
            conditions[next(iter(conditions))] = {"task": value}
    elif kind == "address":
        data["executor"] = pick(
            rng,
            [
                {"plugin": pick(rng, ["dask", "ray"]), "address": "tcp://10.0.0.1:1"},
                {"plugin": ["local"]},
                {"plugin": "nope"},
                {"plugin": "local", "workers": 10**9},
                "local",
            ],
        )
    elif kind == "override":
        conditions = data.get("conditions")
        if isinstance(conditions, dict) and conditions:
            leaf = HOSTILE[rng.integers(len(HOSTILE))]
            conditions[next(iter(conditions))] = {
                "override": {"stages": {"end": {"reward": {"weight": {"r": leaf}}}}}
            }
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def bomb(rng) -> str:
    levels, width = int(rng.integers(3, 10)), int(rng.integers(5, 12))
    lines = [f"b0: &b0 [{', '.join(['lol'] * width)}]"]
    lines += [f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def textual(text: str, rng) -> str:
    kind = pick(rng, TEXTUAL)
    lines = text.splitlines(keepends=True) or [""]
    at = int(rng.integers(len(lines)))
    if kind == "bomb":
        return text + bomb(rng)
    if kind == "recursive":
        return text + pick(rng, ["loop: &s {a: *s}\n", "loop: &s [1, *s]\n"])
    if kind == "deep":
        depth = int(pick(rng, [60, 70, 500, 3000, 30_000]))
        return text + "deep: " + "[" * depth + "]" * depth + "\n"
    if kind == "control":
        char = chr(int(pick(rng, [0x1B, 0x0C, 0x07, 0x7F, 0x85, 0xFFFE, 0x01])))
        pos = int(rng.integers(len(text) + 1))
        return text[:pos] + char + text[pos:]
    if kind == "flip":
        chars = list(text)
        for _ in range(int(rng.integers(1, 6))):
            if chars:
                chars[int(rng.integers(len(chars)))] = pick(rng, list(":-[]{}&*!|>'\"#%@` \n"))
        return "".join(chars)
    if kind == "truncate":
        return text[: int(rng.integers(len(text) + 1))]
    if kind == "huge_name":
        size = int(pick(rng, [10_000, 500_000, 2_000_000]))
        return re.sub(r"(?m)^name: .*$", "name: " + "n" * size, text, count=1)
    if kind == "duplicate":
        lines.insert(at, lines[at])
    elif kind == "indent":
        lines[at] = " " * int(rng.integers(1, 5)) + lines[at]
    elif kind == "nul":
        lines[at] = lines[at].rstrip("\n") + "\x00\n"
    elif kind == "tab":
        lines[at] = "\t" + lines[at]
    return "".join(lines)


def absolute_tasks(data, source: Path):
    """An experiment's task paths made absolute, so a mutated copy elsewhere finds them."""
    if isinstance(data.get("task"), str):
        data["task"] = str((source.parent / data["task"]).resolve())
    for condition in (data.get("conditions") or {}).values():
        if isinstance(condition, dict) and isinstance(condition.get("task"), str):
            condition["task"] = str((source.parent / condition["task"]).resolve())
    return data


def cases(family: str, count: int, rng):
    sources = TASKS if family == "task" else EXPERIMENTS
    bases = []
    for path in sources:
        if path.is_file():
            data = yaml.safe_load(path.read_text())
            if family == "experiment":
                data = absolute_tasks(data, path)
            bases.append((path, data, yaml.safe_dump(data, sort_keys=False)))
    for i in range(count):
        source, data, text = bases[int(rng.integers(len(bases)))]
        if rng.random() < 0.5:
            out = structural(data, rng, family == "experiment")
        else:
            out = textual(text, rng)
        if rng.random() < 0.2:  # a second mutation on top of the first
            out = textual(out, rng)
        yield i, source.name, out


# -- running one case -----------------------------------------------------------------


def _child(argv: list[str], log: Path, cwd: Path) -> None:
    code = 70
    try:
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.chdir(cwd)
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))
        from tddp.cli import main

        sys.argv = ["tddp", *argv]
        try:
            main()
            code = 0
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
        except MemoryError:
            print("fuzz: MemoryError at the 3 GB limit", file=sys.stderr)
            code = 99
        except BaseException:
            traceback.print_exc()
            code = 70
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def run(argv: list[str], log: Path, cwd: Path) -> dict:
    """Run ``tddp ARGV`` in a forked child under the limits; its outcome."""
    sys.stdout.flush()
    sys.stderr.flush()
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:
        _child(argv, log, cwd)
    killed = False
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - start > SECONDS:
            os.kill(pid, signal.SIGKILL)
            _, status, usage = os.wait4(pid, 0)
            killed = True
            break
        time.sleep(0.002)
    seconds = time.monotonic() - start
    output = log.read_text(errors="replace") if log.exists() else ""
    if killed:
        outcome = "over-limit"
    elif os.WIFSIGNALED(status):
        outcome = "signal"
    else:
        code = os.WEXITSTATUS(status)
        if code == 99 or "MemoryError" in output:
            outcome = "over-limit"
        elif code == 70 or "Traceback (most recent call last)" in output:
            outcome = "traceback"
        elif code == 0:
            outcome = "valid"
        elif output.strip():
            outcome = "refused"
        else:
            outcome = "traceback"  # a silent failure is as bad as a traceback
    return {"outcome": outcome, "seconds": seconds, "rss_mb": usage.ru_maxrss / 1024}


def run_case(family: str, text: str, work: Path) -> dict:
    path = work / ("task.yaml" if family == "task" else "experiment.yaml")
    path.write_bytes(text.encode("utf-8", errors="surrogatepass"))
    log = work / "log.txt"
    if family == "experiment":
        result = run(["experiment", str(path), "--check"], log, work)
        result["stage"] = "check"
    else:
        result = run(["validate", str(path)], log, work)
        result["stage"] = "validate"
        if result["outcome"] == "valid" and _simulated(path):
            learned = run(["learn", str(path), "-n", "2", "--db", str(work / "e.sqlite"), "-q"],
                          log, work)  # fmt: skip
            learned["stage"] = "learn"
            learned["learned"] = True
            result = learned
    output = log.read_text(errors="replace") if log.exists() else ""
    result["located"] = bool(LOCATED.search(output))
    result["tail"] = output.strip().splitlines()[-1][:300] if output.strip() else ""
    return result


def command_families(args, rng, scratch: Path, kept: Path, details: list) -> list[list]:
    """The ``cli`` and ``runtime`` families (bench/fuzz_commands.py): one row each."""
    bases = fuzz_commands.bases(scratch)
    if args.numbers or args.paths:
        bases["results"] = fuzz_inputs.results(scratch)
    rows = []
    families = (("cli", args.cli), ("runtime", args.runtime), ("numbers", args.numbers),
                ("paths", args.paths))  # fmt: skip
    for family, count in families:
        tally = {k: 0 for k in ("valid", "refused", "traceback", "over-limit", "signal")}
        spoiled = 0
        slowest = largest = 0.0
        kinds: dict[str, int] = {}
        bad: dict[str, int] = {}  # cases of a kind that did not end valid or refused
        for i in range(count):
            work = scratch / f"{family}-{i}"
            work.mkdir()
            if family == "cli":
                label, commands, guard, check = fuzz_commands.cli_case(rng, i, work, bases)
            elif family == "numbers":
                label, commands, guard, check = fuzz_inputs.numbers_case(rng, i, work, bases)
            elif family == "paths":
                label, commands, guard, check = fuzz_inputs.paths_case(rng, i, work, bases)
            else:
                label, commands, guard, check = fuzz_commands.runtime_case(rng, i, work)
            before = guard.read_bytes() if guard is not None and guard.exists() else None
            log = work / "log.txt"
            order = ["valid", "refused", "over-limit", "signal", "traceback"]
            worst = "valid"
            for argv in commands:
                result = run(argv, log, work)
                worst = max(worst, result["outcome"], key=order.index)
                slowest = max(slowest, result["seconds"])
                largest = max(largest, result["rss_mb"])
            tally[worst] += 1
            kind = ":".join(label.split(":")[:2])
            kinds[kind] = kinds.get(kind, 0) + 1
            if worst not in ("valid", "refused"):
                bad[kind] = bad.get(kind, 0) + 1
            # A refused command leaves the database it was given as it was.
            touched = worst == "refused" and before is not None and guard.read_bytes() != before
            broken = check is not None and not fuzz_commands.consistent(check)
            spoiled += touched or broken
            output = log.read_text(errors="replace") if log.exists() else ""
            tail = output.strip().splitlines()[-1][:300] if output.strip() else ""
            if worst not in ("valid", "refused") or touched or broken:
                kept.mkdir(parents=True, exist_ok=True)
                (kept / f"{family}-{i}.txt").write_text(
                    f"{label}\n{json.dumps(commands)}\n\n{output}", errors="replace"
                )
                why = "touched" if touched else ("inconsistent" if broken else worst)
                details.append({"case": f"{family}-{i}", "label": label, "outcome": why,
                                "tail": tail})  # fmt: skip
                print(f"  {family}-{i} {why} ({label[:80]}): {tail}")
            shutil.rmtree(work, ignore_errors=True)
        rows.append(
            [family, count, tally["valid"], tally["refused"], tally["traceback"],
             tally["over-limit"], tally["signal"], "-", "-", "-", spoiled, round(slowest, 2),
             round(largest, 1)]
        )  # fmt: skip
        print(f"{family} cases by kind: {dict(sorted(kinds.items()))}; not clean: {bad}")
        details.append({"family": family, "kinds": kinds, "not_clean": bad})
    return rows


def _simulated(path: Path) -> bool:
    try:
        data = yaml.safe_load(path.read_text())
        return (data.get("environment") or {}).get("plugin") == "simulated"
    except Exception:  # the file validated, so this only guards the check itself
        return False


def warm_up(work: Path) -> None:
    """Compile the LWR kernels in this process once, so forked children inherit them."""
    import tddp  # noqa: F401
    from tddp.cli import main

    sys.argv = ["tddp", "learn", str(TASKS[0]), "-n", "4", "--db", str(work / "w.sqlite"), "-q"]
    try:
        main()
    except SystemExit:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=1000, help="Mutated task files.")
    parser.add_argument("--experiments", type=int, default=200, help="Mutated experiments.")
    parser.add_argument("--cli", type=int, default=200, help="Command-line and database cases.")
    parser.add_argument("--runtime", type=int, default=60, help="Runtime plugin faults.")
    parser.add_argument("--numbers", type=int, default=150, help="Hostile numbers typed.")
    parser.add_argument("--paths", type=int, default=80, help="Special files as inputs.")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--seconds", type=float, default=20.0, help="Wall-clock limit of one command."
    )
    parser.add_argument("--name", default="fuzz", help="Results: bench/results/NAME.json.")
    args = parser.parse_args()
    global SECONDS
    SECONDS = args.seconds  # a loaded machine needs more than 20 s for a slow command
    os.environ.setdefault("_TYPER_STANDARD_TRACEBACK", "1")  # plain tracebacks, greppable
    # Children run in the forked, warmed-up process (not started again pinned): the
    # reproducible mode changes arithmetic, not what input a command accepts.
    os.environ.setdefault("TDDP_REPRODUCIBLE", "0")
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    rng = np.random.default_rng(args.seed)
    kept = RESULTS / f"{args.name}-cases"
    shutil.rmtree(kept, ignore_errors=True)
    rows, details = [], []
    with tempfile.TemporaryDirectory(prefix="tddp-fuzz-") as scratch:
        warm_up(Path(scratch))
        for family, count in (("task", args.tasks), ("experiment", args.experiments)):
            tally = {k: 0 for k in ("valid", "refused", "traceback", "over-limit", "signal")}
            learned = learn_refused = unlocated = 0
            slowest = largest = 0.0
            for i, source, text in cases(family, count, rng):
                work = Path(scratch) / f"{family}-{i}"
                work.mkdir()
                result = run_case(family, text, work)
                tally[result["outcome"]] += 1
                learned += bool(result.get("learned"))
                if result.get("learned") and result["outcome"] == "refused":
                    learn_refused += 1  # validated, then refused: a check validate lacks
                    print(f"  {family}-{i} ({source}) validated, learn refused: {result['tail']}")
                unlocated += result["outcome"] == "refused" and not result["located"]
                slowest = max(slowest, result["seconds"])
                largest = max(largest, result["rss_mb"])
                if result["outcome"] not in ("valid", "refused"):
                    kept.mkdir(parents=True, exist_ok=True)
                    name = f"{family}-{i}-{result['outcome']}.yaml"
                    (kept / name).write_bytes(text.encode("utf-8", errors="surrogatepass"))
                    details.append({"case": name, "from": source, **result})
                    print(f"  {name} ({source}, {result['stage']}): {result['tail']}")
                shutil.rmtree(work, ignore_errors=True)
            rows.append(
                [family, count, tally["valid"], tally["refused"], tally["traceback"],
                 tally["over-limit"], tally["signal"], learned, learn_refused, unlocated, "-",
                 round(slowest, 2), round(largest, 1)]
            )  # fmt: skip
        if args.cli or args.runtime or args.numbers or args.paths:
            rows += command_families(args, rng, Path(scratch), kept, details)
    columns = ["family", "tried", "valid", "refused", "traceback", "over-limit", "signal",
               "learn-ran", "learn-refused", "refused-unlocated", "touched-or-inconsistent",
               "slowest-s", "peak-rss-MB"]  # fmt: skip
    clean = [r[2] + r[3] for r in rows]  # valid or refused
    print(f"clean (valid or refused): {dict(zip([r[0] for r in rows], clean, strict=True))}")
    report(
        args.name,
        columns,
        rows,
        {"seed": args.seed, "limits": {"seconds": SECONDS, "bytes": MEMORY}, "cases": details},
    )
    if any(r[4] or r[5] or r[6] or (r[10] not in ("-", 0)) for r in rows):
        sys.exit(1)


if __name__ == "__main__":
    main()
