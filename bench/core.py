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
import yaml

sys.path.insert(0, str(Path(__file__).parent))

from _table import report  # noqa: E402

import tddp  # noqa: E402

CHAIN = Path(__file__).parent / "core_chain.yaml"  # 5 stages of linear models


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
        spec = yaml.safe_load(CHAIN.read_text(encoding="utf-8"))
        task = tddp.load_task({**spec, "evaluation": {"kind": kind}})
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
