"""Start-up time: ``import tddp``, ``tddp validate`` and what each imports (-X importtime).

    python bench/startup.py            # 7 runs of each
    python bench/startup.py --runs 3
    python bench/startup.py --lwr      # and an LWR model's first queries at M = 1e5
    git archive e31c5de tddp | tar -x -C /tmp/old && python bench/startup.py --cwd /tmp/old \
        --name startup-e31c5de     # the same at an older revision

Prints a table (minimum and median wall time of fresh processes, the minimum being the
figure least disturbed by other load on a shared machine, and the minimum CPU time, which
load changes much less), the ten slowest top-level imports of
``import tddp`` by ``python -X importtime`` (cumulative microseconds), and writes
bench/results/startup.json. The targets of docs/performance.md: ``import tddp`` <= 0.4 s,
``tddp validate`` of a three-stage file <= 0.8 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _table import report  # noqa: E402

ROOT = Path(__file__).parents[1]
TASK = ROOT / "examples" / "tasks" / "toy-chain.yaml"  # three stages, linear models

COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import tddp": [sys.executable, "-c", "import tddp"],
    "import tddp; load_task": [
        sys.executable,
        "-c",
        f"import tddp; tddp.load_task({str(TASK)!r})",
    ],
    "tddp validate toy-chain": [sys.executable, "-m", "tddp.cli", "validate", str(TASK)],
    "tddp --help": [sys.executable, "-m", "tddp.cli", "--help"],
}
TARGETS = {"import tddp": 0.4, "tddp validate toy-chain": 0.8}

LWR_QUERIES = """
import json, sys, time
sys.path.insert(0, "bench")
import numpy as np
from lwr import D_IN, context, truth
from tddp.plugins.models.lwr import LWRModel
rng = np.random.default_rng(0)
x = rng.uniform(0, 1, (100_000, D_IN))
model = LWRModel(LWRModel.Config(), context(np.tile([0.0, 1.0], (D_IN, 1))))
model.update(x, truth(x))
_ = model.kernel_widths
queries = rng.uniform(0.05, 0.95, (5, D_IN))
cov = np.zeros((5, D_IN, D_IN))
cov[:, np.arange(D_IN), np.arange(D_IN)] = 1e-3
times = []
for i in range(5):
    start = time.perf_counter()
    model.predict(queries[i : i + 1], cov[i : i + 1])
    times.append(time.perf_counter() - start)
print(json.dumps(times))
"""
"""The first five single queries of a fresh LWR model at M = 1e5 (numba's cache warm)."""


def wall(command: list[str], runs: int, cwd: Path = ROOT) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + system) seconds of ``runs`` fresh processes of ``command``.

    On a loaded machine the wall time grows with the load, the CPU time much less.
    """
    times, cpu = [], []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, cwd=cwd)
        times.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return times, cpu


def import_times(statement: str, cwd: Path = ROOT) -> list[tuple[str, int, int]]:
    """(module, self µs, cumulative µs) of every import ``statement`` makes, by -X importtime."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", statement],
        check=True,
        capture_output=True,
        text=True,
        cwd=cwd,
    )
    rows = []
    for line in done.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        own, total, name = line.removeprefix("import time:").split("|")
        rows.append((name.rstrip(), int(own), int(total)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument(
        "--cwd",
        type=Path,
        default=ROOT,
        help="run from this folder: another checkout's tddp (e.g. an older revision "
        "unpacked with git archive) is then imported instead (default: this one)",
    )
    parser.add_argument("--name", default="startup", help="bench/results/NAME.json")
    parser.add_argument(
        "--lwr", action="store_true", help="also time an LWR model's first queries at M = 1e5"
    )
    args = parser.parse_args()
    rows = []
    for name, command in COMMANDS.items():
        times, cpu = wall(command, args.runs, args.cwd)
        target = TARGETS.get(name)
        rows.append(
            [
                name,
                round(min(times), 3),
                round(statistics.median(times), 3),
                round(min(cpu), 3),
                target,
                None if target is None else ("yes" if min(times) <= target else "no"),
            ]
        )
    imports = import_times("import tddp", args.cwd)
    # Each package's own import, wherever it first happens (e.g. numpy under tddp.core).
    top = [(n.strip(), own, total) for n, own, total in imports if "." not in n.strip()]
    top = [row for row in top if row[0] not in ("tddp", "site", "encodings")]
    top.sort(key=lambda row: -row[2])
    heavy = {"cma", "scipy", "scipy.stats", "numba", "matplotlib", "jax", "mujoco"}
    loaded = sorted({n.strip() for n, _, _ in imports} & heavy)
    print("slowest packages `import tddp` imports (-X importtime, cumulative):")
    for name, _, total in top[:10]:
        print(f"  {total / 1e3:8.1f} ms  {name}")
    print(f"heavy libraries imported by `import tddp`: {', '.join(loaded) or 'none'}\n")
    queries = None
    if args.lwr:
        command = [sys.executable, "-c", LWR_QUERIES]
        subprocess.run(command, check=True, capture_output=True, cwd=ROOT)  # warms the cache
        done = subprocess.run(command, check=True, capture_output=True, text=True, cwd=ROOT)
        queries = json.loads(done.stdout)
        print("LWR at M = 1e5, a fresh model's first queries (ms): "
              + ", ".join(f"{t * 1e3:.1f}" for t in queries) + "\n")  # fmt: skip
    report(
        args.name,
        ["command", "min s", "median s", "min CPU s", "target s", "met (wall)"],
        rows,
        {
            "runs": args.runs,
            "cwd": str(args.cwd),
            "load_average": os.getloadavg(),
            "import_tddp_top": [
                {"module": n, "cumulative_us": t, "self_us": s} for n, s, t in top[:20]
            ],
            "heavy_imported": loaded,
            "lwr_first_queries_s": queries,
        },
    )


if __name__ == "__main__":
    main()
