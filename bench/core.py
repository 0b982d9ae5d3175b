"""Forward + backward on a 5-stage chain of linear models: one evaluation vs a batch.

    python bench/core.py [--repeats 5]

Reports µs per single evaluation (J and ∂J/∂a for one action sequence), µs per candidate
in a batch of 1000, and their ratio. Target: the batch costs at most 1/20 of 1000 single
calls.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

from _table import report  # noqa: E402
from conftest import chain_task  # noqa: E402

import tddp  # noqa: E402


def best_of(repeats, function):
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rows = []
    for kind in ("sum", "ucb"):
        task = tddp.load_task(chain_task(0, n_stages=5, evaluation={"kind": kind}, action_every=1))
        info = task.graph.stages["s0"]
        problem = task.problem("s0", {"s0": (np.zeros(info.dim), np.zeros((info.dim,) * 2))})
        rng = np.random.default_rng(0)
        singles = rng.uniform(-1, 1, (1000, problem.dim))

        def one_by_one(problem=problem, singles=singles):
            for flat in singles:
                problem.evaluate(flat[None])

        single = best_of(args.repeats, one_by_one) / 1000
        batch = best_of(args.repeats, lambda p=problem, s=singles: p.evaluate(s))
        rows.append(
            [
                kind,
                problem.dim,
                single * 1e6,
                batch / 1000 * 1e6,
                batch / (single * 1000),
            ]
        )
    report(
        "core",
        [
            "evaluation",
            "actions K",
            "µs single",
            "µs/candidate (batch 1000)",
            "batch / 1000 singles",
        ],
        rows,
        {"target": "batch / 1000 singles <= 0.05"},
    )


if __name__ == "__main__":
    main()
