"""Peak memory of planning large candidate sets, which the planners score in chunks.

    python bench/memory_budget.py                       # the three cases, default budget
    python bench/memory_budget.py --budget 64MiB        # TDDP_MEMORY_BUDGET for each run
    python bench/memory_budget.py --limit-gb 5          # each run under `ulimit -v` 5 GB

Writes three task files of one action stage (N actions, a linear model) to a temporary
folder and runs ``/usr/bin/time -v tddp plan FILE --stage s0 --state '{"p": 0.1}'`` on
each, nice -n 10: ``random`` with 100 actions and 100 000 samples (one batch would be an
array of (100000, 101, 101), 7.6 GiB), ``gd`` with 50 actions and ``init_samples``
100 000, ``ilqr`` with 200 actions, 100 starts and 10 000 ``init_samples``. It prints
each run's exit code, peak resident memory and wall time, and the first line of an
error, and writes bench/results/memory_budget.json. Wall times depend on the load.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "random, 100 actions, samples 100000": (100, {"plugin": "random", "samples": 100_000}),
    "gd, 50 actions, init_samples 100000": (50, {"plugin": "gd", "init_samples": 100_000}),
    "ilqr, 200 actions, 100 starts, init_samples 10000": (
        200,
        {"plugin": "ilqr", "starts": 100, "init_samples": 10_000},
    ),
}


def task(actions: int, planner: dict) -> dict:
    weights = [[0.01] * actions]
    return {
        "name": f"wide-{planner['plugin']}",
        "stages": {
            "s0": {
                "state": {"p": [-1.0, 1.0]},
                "action": {f"u{i}": [-1.0, 1.0] for i in range(actions)},
            },
            "end": {
                "state": {"q": None},
                "reward": {"plugin": "quadratic", "target": {"q": 0.5}, "weight": {"q": 1.0}},
            },
        },
        "processes": [
            {"from": ["s0"], "to": "end", "model": {"plugin": "linear", "A": [[1.0]], "B": weights}}
        ],
        "planner": planner,
    }


def run(path: Path, env: dict, limit_kb: int | None) -> dict:
    command = f"/usr/bin/time -v nice -n 10 {sys.executable} -m tddp plan {path} --stage s0 "
    command += "--state '{\"p\": 0.1}'"
    if limit_kb:
        command = f"ulimit -v {limit_kb}; {command}"
    done = subprocess.run(["bash", "-c", command], capture_output=True, text=True, env=env)
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr)
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", done.stderr)
    error = next((line for line in done.stderr.splitlines() if line.startswith("error")), "")
    return {
        "exit": done.returncode,
        "peak_mb": round(int(peak.group(1)) / 1024, 1) if peak else None,
        "wall": wall.group(1) if wall else None,
        "error": error[:300],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", help="TDDP_MEMORY_BUDGET for each run (default: unset)")
    parser.add_argument("--limit-gb", type=float, help="each run under ulimit -v of this size")
    args = parser.parse_args()
    env = dict(os.environ)
    if args.budget:
        env["TDDP_MEMORY_BUDGET"] = args.budget
    limit = int(args.limit_gb * 1e6) if args.limit_gb else None
    rows = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, (actions, planner) in CASES.items():
            path = Path(folder) / f"{planner['plugin']}.yaml"
            path.write_text(yaml.safe_dump(task(actions, planner), sort_keys=False))
            rows[name] = run(path, env, limit)
            row = rows[name]
            print(f"{name:52} exit {row['exit']}  peak {row['peak_mb']} MB  {row['wall']}")
            if row["error"]:
                print(f"    {row['error']}")
    out = ROOT / "bench" / "results" / "memory_budget.json"
    out.write_text(json.dumps({"budget": args.budget, "limit_gb": args.limit_gb, **rows}, indent=1))
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
