"""Planning cost against the number of skill selections.

    python bench/selections.py [--selections 1 2 3 4 5] [--skills 2] [--seeds 3]
                               [--planners gd cma ilqr]

The start stage feeds S selecting stages d1 … dS in parallel; each chooses one of K
skills, a skill being a stage with a 1-D action and a rewarded outcome (y = x + u,
target +0.5 for the first skill and −0.5 … for the others). `Task.plan` enumerates the
K^S assignments and plans each in full, so the time of a plan should grow as K^S; the
table gives, per S, the assignments, the median CPU time of ``--seeds`` plans per planner,
its ratio to the S = 1 row measured in the same run, and the ratio per assignment.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))

from _table import report  # noqa: E402

import tddp  # noqa: E402


def skills_task(selections: int, skills: int) -> tddp.Task:
    stages = {"start": {"state": {"x": [-1.0, 1.0]}}}
    processes = []
    targets = np.linspace(0.5, -0.5, skills)
    for i in range(selections):
        names = [f"d{i}s{k}" for k in range(skills)]
        stages[f"d{i}"] = {"state": {"x": None}, "select": names}
        processes.append({"from": ["start"], "to": f"d{i}", "model": _identity()})
        for k, name in enumerate(names):
            stages[name] = {"state": {"x": None}, "action": {"u": [-0.3, 0.3]}}
            stages[f"{name}y"] = {
                "state": {"y": None},
                "reward": {"plugin": "quadratic", "target": {"y": float(targets[k])}},
            }
            processes.append({"from": [f"d{i}"], "to": name, "model": _identity()})
            processes.append(
                {
                    "from": [name],
                    "to": f"{name}y",
                    "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]},
                }
            )
    return tddp.load_task({"name": f"selections-{selections}", "stages": stages,
                           "processes": processes})  # fmt: skip


def _identity() -> dict:
    return {"plugin": "linear", "A": [[1.0]]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--selections", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--skills", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--planners", nargs="+", default=["gd", "cma", "ilqr"])
    args = parser.parse_args()
    rows, base = [], {}
    for count in args.selections:
        task = skills_task(count, args.skills)
        assignments = len(task.selection_choices("start"))
        row: list = [count, assignments]
        for name in args.planners:
            times = []
            for seed in range(args.seeds):
                planner = task.planner({"plugin": name})
                began = time.process_time()
                task.plan("start", {"x": 0.2}, seed=seed, planner=planner)
                times.append(time.process_time() - began)
            median = float(np.median(times))
            base.setdefault(name, (median, assignments))
            ratio = median / base[name][0]
            row += [median, ratio, ratio / (assignments / base[name][1])]
        rows.append(row)
    columns = ["S", "assignments"]
    for name in args.planners:
        columns += [f"{name} CPU s", f"{name} ×S=1", f"{name} × per assignment"]
    report("selections", columns, rows, {"skills": args.skills, "seeds": args.seeds})


if __name__ == "__main__":
    main()
