"""The pause the LWR compile note announces: a short learning run with an empty numba cache
against the same run with the cache filled.

    python bench/lwr_compile.py              # 3 repeats
    python bench/lwr_compile.py --repeats 1

Each repeat points ``NUMBA_CACHE_DIR`` at a fresh directory and runs, in two fresh
processes, 6 episodes of the analytic LWR task (tests/data/learn-task.yaml): the first
compiles every kernel the run uses (the note's pause), the second loads them from the
cache. The compile cost is the difference of the two, as wall time and as CPU time
(user + system of the process); CPU time is what load on a shared machine changes least,
and it is the pause on an idle machine. Prints a table and writes
bench/results/lwr_compile.json.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _table import report  # noqa: E402

ROOT = Path(__file__).parents[1]
TASK = ROOT / "tests" / "data" / "learn-task.yaml"
COLUMNS = ["repeat", "cold wall s", "warm wall s", "cold CPU s", "warm CPU s", "compile CPU s"]
COLUMNS.append("load avg")
RUN = """
import sys, time, tddp
began = time.perf_counter()
tddp.learn(tddp.load_task(sys.argv[1]), episodes=6, database=sys.argv[2], seed=0, progress=False)
print(time.perf_counter() - began)
"""


def one_run(cache: str, database: str) -> tuple[float, float]:
    """Wall and CPU seconds of one learning run in a fresh process with ``cache``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(
        [sys.executable, "-c", RUN, str(TASK), database],
        env={**os.environ, "NUMBA_CACHE_DIR": cache},
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode:
        raise SystemExit(f"the learning run failed:\n{done.stderr[-3000:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return float(done.stdout.strip().splitlines()[-1]), cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = []
    for repeat in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="tddp-numba-") as cache:
            cold = one_run(cache, str(Path(cache) / "cold.sqlite"))
            warm = one_run(cache, str(Path(cache) / "warm.sqlite"))
        load = os.getloadavg()[0]
        rows.append([repeat, cold[0], warm[0], cold[1], warm[1], cold[1] - warm[1], load])
    report(
        "lwr_compile",
        COLUMNS,
        rows,
        {"task": str(TASK.relative_to(ROOT)), "episodes": 6},
    )


if __name__ == "__main__":
    main()
