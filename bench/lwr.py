"""Benchmark of the ``lwr`` model: latency, throughput, scaling in M, and input scaling.

    python bench/lwr.py            # full run (M up to 100 000), about a minute
    python bench/lwr.py --quick    # M up to 10 000

Prints tables and writes bench/results/lwr.json. D_in = 7, D_out = 5; inputs uniform in
the unit cube (bounds [0, 1]); each query has its own diagonal input covariance (so the
expectation improvement cannot share work between queries). The naive reference is a
straightforward loop over samples per query, as in the authors' code, measured in the same
run on the same data.

BLAS runs on one thread (unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS say otherwise):
on a shared 2-core machine, multi-threaded matrix-vector products stall for milliseconds
whenever the other core is busy, which swamps single-query timings.
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from tddp.core.graph import ProcessContext  # noqa: E402
from tddp.plugins.models.lwr import LWRModel  # noqa: E402

D_IN, D_OUT = 7, 5
RESULTS = Path(__file__).resolve().parent / "results" / "lwr.json"


def truth(x: np.ndarray, rng_seed: int = 0) -> np.ndarray:
    w = np.random.default_rng(rng_seed).standard_normal((D_IN, D_OUT))
    return np.sin(2.0 * x @ w) + 0.1 * (x @ w) ** 2


def context(bounds: np.ndarray) -> ProcessContext:
    dim = len(bounds)
    return ProcessContext(
        name="bench", inputs=("a",), output="b",
        input_names=tuple(f"x{i}" for i in range(dim)),
        output_names=tuple(f"y{i}" for i in range(D_OUT)),
        input_bounds=np.asarray(bounds, float), output_bounds=np.full((D_OUT, 2), np.nan),
        state_dim=dim, action_dim=0,
    )  # fmt: skip


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def naive_predict(model: LWRModel, x: np.ndarray, cov: np.ndarray, expectation: bool):
    """One query the way the authors' code does it: a Python loop over the samples."""
    xs, ys = model.samples
    scale = model.input_scale
    widths = model.kernel_widths
    var = np.diag(cov) / scale**2 if expectation else np.zeros(len(x))
    q = x / scale
    count = len(xs)
    weights = np.empty(count)
    for k in range(count):
        diff = q - xs[k] / scale
        weights[k] = math.exp(-0.5 * float(np.sum(diff * diff / (widths[k] ** 2 + var))))
    design = np.c_[xs, np.ones(count)]
    weighted = design * weights[:, None]
    beta = np.linalg.solve(design.T @ weighted + 1e-4 * np.eye(D_IN + 1), weighted.T @ ys)
    err = design @ beta - ys
    q_cov = (err * weights[:, None]).T @ err / (weights.sum() * (1.0 - (D_IN + 1) / count))
    jac = beta[:-1].T
    return np.r_[x, 1.0] @ beta, jac @ cov @ jac.T + q_cov, jac


def speed(sizes, rng) -> list[dict]:
    rows = []
    for count in sizes:
        x = rng.uniform(0, 1, (count, D_IN))
        y = truth(x)
        queries = rng.uniform(0.05, 0.95, (1000, D_IN))
        cov = np.zeros((1000, D_IN, D_IN))
        cov[:, np.arange(D_IN), np.arange(D_IN)] = rng.uniform(1e-4, 2e-3, (1000, D_IN))
        ctx = context(np.tile([0.0, 1.0], (D_IN, 1)))
        for expectation in (True, False):
            model = LWRModel(LWRModel.Config(expectation=expectation), ctx)
            start = time.perf_counter()
            model.update(x, y)
            _ = model.kernel_widths  # derive widths and caches
            build = time.perf_counter() - start
            single_s, batch_s, naive_s = measure(model, queries, cov, expectation)
            mean, _, _ = model.predict(queries[:200], cov[:200])
            rows.append({
                "M": count, "expectation": expectation, "build_ms": build * 1e3,
                "single_us": single_s * 1e6, "batch1000_ms": batch_s * 1e3,
                "naive_single_us": naive_s * 1e6, "speedup": naive_s / single_s,
                "path": "pruned" if count >= model.config.tree_min_samples else "exact",
                "mae_vs_truth": float(np.abs(mean - truth(queries[:200])).mean()),
            })  # fmt: skip
            print(_speed_line(rows[-1]), flush=True)
    return rows


def measure(model: LWRModel, queries, cov, expectation: bool) -> tuple[float, float, float]:
    """Seconds per single query, per batch of 1000, and per naive single query."""
    count = model.sample_count
    model.predict(queries[:1], cov[:1])  # warm-up (builds the trees of large memories)
    singles = 100 if count < 100000 else 40

    def single():
        for i in range(singles):
            model.predict(queries[i : i + 1], cov[i : i + 1])

    naive_n = {100: 20, 1000: 5}.get(count, 1)

    def naive():
        for i in range(naive_n):
            naive_predict(model, queries[i], cov[i], expectation)

    single_s = best_time(single, 3) / singles
    batch_s = best_time(lambda: model.predict(queries, cov), 3)
    naive_s = best_time(naive, 1 if count >= 10000 else 2) / naive_n
    return single_s, batch_s, naive_s


def _speed_line(r: dict) -> str:
    return (f"| {r['M']:>7} | {'on ' if r['expectation'] else 'off'} | {r['path']:>6} | "
            f"{r['build_ms']:9.1f} | {r['single_us']:9.0f} | {r['batch1000_ms']:9.1f} | "
            f"{r['naive_single_us']:11.0f} | {r['speedup']:6.0f}x |")  # fmt: skip


def growth(rows: list[dict]) -> list[dict]:
    """Log-log slope of cost against M between consecutive sizes (1 = linear)."""
    out = []
    for expectation in (True, False):
        sub = [r for r in rows if r["expectation"] == expectation]
        for a, b in zip(sub, sub[1:], strict=False):
            ratio = math.log(b["M"] / a["M"])
            out.append({
                "expectation": expectation, "from": a["M"], "to": b["M"],
                "single_slope": math.log(b["single_us"] / a["single_us"]) / ratio,
                "batch_slope": math.log(b["batch1000_ms"] / a["batch1000_ms"]) / ratio,
            })  # fmt: skip
    return out


def pouring_like(count: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States mixing metres, speeds and amounts, as the pouring task's do."""
    low = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    high = np.array([0.3, 0.3, 2.0, 2.0, 300.0, 300.0, 1.0])  # m, m, m/s, m/s, amount×2, a
    x = low + (high - low) * rng.uniform(size=(count, D_IN))
    unit = (x - low) / (high - low)
    return x, truth(unit), np.c_[low, high]


def input_scaling(sizes, rng) -> list[dict]:
    rows = []
    for count in sizes:
        x, y, bounds = pouring_like(count, rng)
        q, yq, _ = pouring_like(500, rng)
        for scaling in ("bounds", "data", "none"):
            model = LWRModel(LWRModel.Config(scaling=scaling), context(bounds))
            model.update(x, y)
            mean, _, _ = model.predict(q, np.zeros((500, D_IN, D_IN)))
            rows.append({"M": count, "scaling": scaling, "mae": float(np.abs(mean - yq).mean())})
            print(f"| {count:>6} | {scaling:>6} | {rows[-1]['mae']:.4f} |", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="M up to 10 000 only")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    sizes = [100, 1000, 10000] if args.quick else [100, 1000, 10000, 100000]
    print("| M       | ex  | path  | build ms  | single µs | batch1000 ms | naive µs | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    rows = speed(sizes, rng)
    slopes = growth(rows)
    print("\n| ex | M from → to | single-query slope | batch slope |\n|---|---|---|---|")
    for s in slopes:
        print(
            f"| {'on ' if s['expectation'] else 'off'} | {s['from']} → {s['to']} | "
            f"{s['single_slope']:.2f} | {s['batch_slope']:.2f} |"
        )
    print("\n| M | scaling | MAE (pouring-like units) |\n|---|---|---|")
    scaling_rows = input_scaling([300, 3000], rng)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
                    "load_average": os.getloadavg(),
                    "processor": platform.processor() or platform.machine()},
        "speed": rows, "growth": slopes, "input_scaling": scaling_rows,
    }, indent=2))  # fmt: skip
    print(f"\nwrote {RESULTS}")


if __name__ == "__main__":
    main()
