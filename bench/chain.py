"""Planning cost against the horizon: an N-stage analytic chain.

    python bench/chain.py [--stages 5 10 20 50 100] [--seeds 3] [--planners gd ilqr cma]
                          [--profile N] [--profile-stages 50]

Stages s0 … s{N-1} hold a 2-D state and a 1-D action each; s{N} holds the reward. Every
process is the same noisy linear model (a damped rotation driven through its second
dimension, noise 1e-4·I), the reward is quadratic at the end stage only. For every N
the table gives the time of one evaluation (J and ∂J/∂a of one action sequence, best of
20), the median wall and CPU (process) time of ``--seeds`` plans per planner
(exploration noise off; CPU time is less disturbed by other loads on a shared machine)
and the mean predicted J over the same plans; the last row holds each column's fitted
slope of log(time) against log(N). ``gd-sequential`` (Alg. 1's stage-by-stage sweep, O(N²) per
sweep) can be added to the planners. ``--profile K`` prints the K costliest functions
(cumulative, cProfile) of one gd plan at ``--profile-stages``.

BLAS runs on one thread (unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS say otherwise):
on a shared 2-core machine a multi-threaded factorisation of a K×K matrix stalls
whenever the other core is busy (ilqr's box QP at K = 100 took 30× longer).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))

from _table import report  # noqa: E402

import tddp  # noqa: E402

ROTATION = 0.1  # rad per stage
DAMPING = 0.98
DRIVE = 0.3
NOISE = 1e-4
TARGET = {"p": 0.5, "v": 0.2}
START = {"p": 0.0, "v": 0.0}
PLANNERS = {
    "gd": {"plugin": "gd", "noise": False},
    "gd-sequential": {"plugin": "gd", "noise": False, "sweep": "sequential"},
    "ilqr": {"plugin": "ilqr"},
    "cma": {"plugin": "cma"},
}


def chain_spec(stages: int, planner: dict | None = None) -> dict:
    """The task: ``stages`` action stages and one rewarded end stage."""
    c, s = np.cos(ROTATION) * DAMPING, np.sin(ROTATION) * DAMPING
    model = {
        "plugin": "linear",
        "A": [[c, s], [-s, c]],
        "B": [[0.0], [DRIVE]],
        "noise": (NOISE * np.eye(2)).tolist(),
    }
    spec_stages = {}
    for n in range(stages):
        bounds = [-1.0, 1.0] if n == 0 else None
        spec_stages[f"s{n}"] = {
            "state": {"p": bounds, "v": bounds},
            "action": {"u": [-1.0, 1.0]},
        }
    spec_stages[f"s{stages}"] = {
        "state": {"p": None, "v": None},
        "reward": {"plugin": "quadratic", "target": TARGET, "weight": {"p": 1.0, "v": 1.0}},
    }
    return {
        "name": f"chain-{stages}",
        "stages": spec_stages,
        "processes": [
            {"from": [f"s{n}"], "to": f"s{n + 1}", "model": model} for n in range(stages)
        ],
        "planner": planner or PLANNERS["gd"],
    }


def evaluate_seconds(task, stages: int, repeats: int = 20) -> float:
    actions = {f"s{n}": {"u": 0.1} for n in range(stages)}
    best = np.inf
    for _ in range(repeats):
        began = time.perf_counter()
        task.evaluate("s0", START, actions)
        best = min(best, time.perf_counter() - began)
    return best


def slope(ns, values) -> float:
    """Least-squares slope of log(value) against log(N)."""
    return float(np.polyfit(np.log(ns), np.log(values), 1)[0])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stages", type=int, nargs="+", default=[5, 10, 20, 50, 100])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument(
        "--planners", nargs="+", default=["gd", "ilqr", "cma"], choices=list(PLANNERS)
    )
    parser.add_argument("--profile", type=int, default=0, metavar="K")
    parser.add_argument("--profile-stages", type=int, default=50)
    parser.add_argument("--name", default="chain", help="results/NAME.json")
    args = parser.parse_args(argv)

    rows, raw = [], {}
    for stages in args.stages:
        task = tddp.load_task(chain_spec(stages))
        evaluate_ms = evaluate_seconds(task, stages) * 1e3
        row = [stages, evaluate_ms]
        values, cpu_row = [], []
        for name in args.planners:
            planner = task.planner(PLANNERS[name])
            task.plan("s0", START, seed=0, planner=planner)  # warm-up (imports, caches)
            times, cpu, predicted = [], [], []
            for seed in range(args.seeds):
                began = time.process_time()
                plan = task.plan("s0", START, seed=seed, planner=task.planner(PLANNERS[name]))
                cpu.append(time.process_time() - began)
                times.append(plan.seconds)
                predicted.append(plan.value)
            raw[f"{name} N={stages}"] = {
                "seconds": times,
                "cpu_seconds": cpu,
                "predicted_j": predicted,
            }
            row.append(float(np.median(times)))
            cpu_row.append(float(np.median(cpu)))
            values.append(float(np.mean(predicted)))
            print(
                f"  N={stages} {name}: {np.median(times):.3f} s, J {np.mean(predicted):.5f}",
                file=sys.stderr,
            )
        rows.append(row + cpu_row + values)
    ns = [r[0] for r in rows]
    count = len(args.planners)
    slopes = ["slope"] + [slope(ns, [r[1 + i] for r in rows]) for i in range(1 + 2 * count)]
    slopes += [""] * count
    columns = ["N", "evaluate ms"]
    columns += [f"{name} plan s" for name in args.planners]
    columns += [f"{name} cpu s" for name in args.planners]
    columns += [f"{name} predicted J" for name in args.planners]
    report(
        args.name,
        columns,
        rows + ([slopes] if len(rows) > 1 else []),
        {
            "seeds": args.seeds,
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
            "planners": {name: PLANNERS[name] for name in args.planners},
            "runs": raw,
        },
    )
    if args.profile:
        task = tddp.load_task(chain_spec(args.profile_stages))
        planner = task.planner(PLANNERS["gd"])
        task.plan("s0", START, seed=0, planner=planner)
        profile = cProfile.Profile()
        profile.enable()
        task.plan("s0", START, seed=1, planner=task.planner(PLANNERS["gd"]))
        profile.disable()
        print(f"-- profile: one gd plan at N = {args.profile_stages}", file=sys.stderr)
        stats = pstats.Stats(profile, stream=sys.stderr)
        stats.sort_stats("cumulative").print_stats(args.profile)


if __name__ == "__main__":
    main()
