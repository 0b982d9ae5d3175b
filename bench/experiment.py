"""Experiment benchmark: speed-up of the quick Fig. 8 experiment with 1 and 2 local workers,
and the per-trial overhead of each executor on a trivial task.

    python bench/experiment.py                 # both parts
    python bench/experiment.py --overhead-only # executors only (seconds, not minutes)

Writes bench/results/experiment.json. Run on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _table import report  # noqa: E402

from tddp.core import registry  # noqa: E402
from tddp.experiments import load_experiment, run_experiment  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FIG8 = ROOT / "tasks" / "pouring" / "experiments" / "fig8-quick.yaml"
TRIVIAL_TRIALS = 24


def trivial_experiment(folder: Path) -> Path:
    """The toy chain with a random planner: 24 trials of one episode each (~1 ms of work)."""
    path = folder / "trivial.yaml"
    path.write_text(
        "name: trivial\n"
        f"task: {ROOT / 'examples' / 'tasks' / 'toy-chain.yaml'}\n"
        f"kind: online\ntrials: {TRIVIAL_TRIALS}\nonline: {{episodes: 1}}\n"
        "conditions: {A: }\n"
    )
    return path


def startup_seconds(block) -> float:
    """Seconds to start an executor's workers and get one trivial result back."""
    began = time.perf_counter()
    with registry.make("executor", block) as pool:
        list(pool.map(len, [[1]]))
        return time.perf_counter() - began


def overhead_rows() -> list[list]:
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        experiment = load_experiment(trivial_experiment(Path(folder)))
        for plugin, module in (("local", None), ("dask", "distributed"), ("ray", "ray")):
            if module and importlib.util.find_spec(module) is None:
                continue
            block = {"plugin": plugin, "workers": 2}
            startup = startup_seconds(block)
            with tempfile.TemporaryDirectory() as out:
                began = time.perf_counter()
                run_experiment(experiment, out, block, progress=False)
                total = time.perf_counter() - began
            rows.append(
                [
                    "overhead",
                    plugin,
                    2,
                    round(startup, 2),
                    round(total, 2),
                    round(1000 * (total - startup) / TRIVIAL_TRIALS, 1),
                    "",
                ]
            )
    return rows


def fig8_rows() -> list[list]:
    experiment = load_experiment(FIG8)
    rows, base = [], None
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as out:
            began = time.perf_counter()
            run_experiment(experiment, out, {"plugin": "local", "workers": workers}, progress=False)
            wall = time.perf_counter() - began
        base = base or wall
        rows.append(["fig8-quick", "local", workers, "", round(wall, 1), "", round(base / wall, 2)])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--overhead-only", action="store_true")
    args = parser.parse_args()
    rows = overhead_rows()
    if not args.overhead_only:
        rows += fig8_rows()
    report(
        "experiment",
        ["what", "executor", "workers", "startup s", "wall s", "per trial ms", "speed-up"],
        rows,
        {"trivial_trials": TRIVIAL_TRIALS},
    )


if __name__ == "__main__":
    main()
