"""The reproducible mode across simulated machines: rewards with and without it.

A machine differs from another, for tddp's arithmetic, by the kernels its libraries pick
for its CPU: OpenBLAS's core type, numpy's SIMD loops, numba's target. This script forces
those choices (``OPENBLAS_CORETYPE``, ``NPY_DISABLE_CPU_FEATURES``, ``NUMBA_CPU_NAME``) the
way other machines would make them, runs ``tddp learn`` under each, once with the mode
off (``TDDP_REPRODUCIBLE=0``) and once with it on, and compares the rewards bit for bit
with the first configuration's. It also gives each run's wall time (the mode's cost).

    python bench/reproducible.py                                   # pouring St5, 12 episodes
    python bench/reproducible.py --task examples/tutorial-1/slide.yaml -n 20
    python bench/reproducible.py --cost 3 -n 6       # the mode's cost: on/off alternated

The first run of a numba target compiles the LWR kernels (10-30 s, once per target); run
it twice to time warm runs. tests/cli/test_reproducible.py checks a short case.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _table import report  # noqa: E402

ROOT = Path(__file__).parents[1]

MACHINES = {
    "host": {},
    "Sandybridge BLAS": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "Nehalem (no AVX)": {
        "OPENBLAS_CORETYPE": "Nehalem",
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
        "NUMBA_CPU_NAME": "nehalem",
        "NUMBA_CPU_FEATURES": "",
    },
    "Zen BLAS, haswell numba": {
        "OPENBLAS_CORETYPE": "Zen",
        "NUMBA_CPU_NAME": "haswell",
        "NUMBA_CPU_FEATURES": "",
    },
}
"""Simulated machines: what their libraries would pick, forced by environment variables."""

CLEAN = (
    "OPENBLAS_CORETYPE",
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "MKL_CBWR",
    "NPY_DISABLE_CPU_FEATURES",
    "NUMBA_CPU_NAME",
    "NUMBA_CPU_FEATURES",
    "NUMBA_DISABLE_INTEL_SVML",
    "XLA_FLAGS",
    "TDDP_REPRODUCIBLE",
)


def run(task: str, episodes: int, machine: dict, mode: bool, folder: Path) -> tuple[list, float]:
    """The rewards of ``tddp learn task -n episodes`` on a simulated machine, and its time."""
    env = {k: v for k, v in os.environ.items() if k not in CLEAN}
    env.update(machine)
    env["TDDP_REPRODUCIBLE"] = "1" if mode else "0"
    db = folder / f"run-{time.monotonic_ns()}.sqlite"
    command = [sys.executable, "-m", "tddp.cli", "learn", task, "-n", str(episodes)]
    start = time.perf_counter()
    done = subprocess.run(
        [*command, "--db", str(db), "--quiet"], env=env, capture_output=True, text=True
    )
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"tddp learn failed ({machine}, mode {mode}):\n{done.stderr}")
    return rewards(db), seconds


def episode_seconds(db: Path) -> list[float]:
    """Every episode's wall seconds (ended - started), from the database."""
    import sqlite3

    with sqlite3.connect(db) as connection:
        rows = connection.execute("SELECT ended - started FROM episodes ORDER BY episode_index")
        return [row[0] for row in rows]


def cost(task: str, episodes: int, repeats: int, folder: Path) -> None:
    """Episode time on this machine with the mode off and on, runs alternated."""
    times: dict[str, list[float]] = {"off": [], "on": []}
    for _ in range(repeats):
        for mode in (False, True):
            before = set(folder.glob("*.sqlite"))
            run(task, episodes, {}, mode, folder)
            (db,) = set(folder.glob("*.sqlite")) - before
            times["on" if mode else "off"] += episode_seconds(db)
    rows = [
        [mode, len(values), sum(values) / len(values), sorted(values)[len(values) // 2]]
        for mode, values in times.items()
    ]
    report(
        "reproducible-cost",
        ["mode", "episodes", "mean s", "median s"],
        rows,
        {"task": task, "episodes": episodes, "repeats": repeats, "seconds": times},
    )


def rewards(db: Path) -> list:
    """Every episode's total reward, in order (None for a failed one)."""
    import sqlite3

    with sqlite3.connect(db) as connection:
        rows = connection.execute("SELECT total_reward FROM episodes ORDER BY episode_index")
        return [row[0] for row in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=str(ROOT / "tasks" / "pouring" / "st5.yaml"))
    parser.add_argument("-n", "--episodes", type=int, default=12)
    parser.add_argument("--machines", nargs="*", default=list(MACHINES))
    parser.add_argument("--cost", type=int, metavar="REPEATS", help="time the mode instead")
    args = parser.parse_args()
    if args.cost:
        with tempfile.TemporaryDirectory() as folder:
            cost(args.task, args.episodes, args.cost, Path(folder))
        return
    rows, runs = [], {}
    with tempfile.TemporaryDirectory() as folder:
        for mode in (False, True):
            reference = None
            for name in args.machines:
                values, seconds = run(args.task, args.episodes, MACHINES[name], mode, Path(folder))
                reference = values if reference is None else reference
                same = values == reference
                pairs = enumerate(zip(values, reference, strict=False))
                first = next((i + 1 for i, (a, b) in pairs if a != b), None)
                last10 = [v for v in values[-10:] if v is not None]
                rows.append(
                    [
                        "on" if mode else "off",
                        name,
                        round(seconds, 1),
                        "yes" if same else f"no (from episode {first})",
                        sum(last10) / len(last10) if last10 else None,
                    ]
                )
                runs[f"{'on' if mode else 'off'}/{name}"] = {"seconds": seconds, "rewards": values}
    report(
        "reproducible",
        ["mode", "machine", "wall s", "bit-identical to the first", "last-10 mean"],
        rows,
        {"task": args.task, "episodes": args.episodes, "machines": MACHINES, "runs": runs},
    )


if __name__ == "__main__":
    main()
