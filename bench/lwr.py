"""Benchmark of the ``lwr`` model: latency, throughput, scaling in M, and input scaling.

    python bench/lwr.py            # full run (M up to 100 000), about a minute
    python bench/lwr.py --quick    # M up to 10 000

Prints tables and writes bench/results/lwr.json. D_in = 7, D_out = 5; inputs uniform in
the unit cube (bounds [0, 1]); each query has its own diagonal input covariance (so the
expectation improvement cannot share work between queries). The baseline is the authors'
approach (``lwr_authors.AuthorsLWR``: a Python loop over the samples for the weights, a
dense M × M weight matrix, an explicit inverse), measured in the same run on the same data
and kernel widths, at M ≤ 10 000 (at 100 000 its weight matrix would need 80 GB).

Timings are the minimum and the median over repeats (stated in the JSON): the machine is
shared, and the minimum is the figure least disturbed by the other core's load.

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
from lwr_authors import AuthorsLWR  # noqa: E402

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


def timings(fn, repeats: int) -> tuple[float, float]:
    """(minimum, median) seconds of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), float(np.median(times))


#: Query variance of the single-query target (0.01·I in the unit cube).
ISOTROPIC_VAR = 0.01


def speed(sizes, rng) -> list[dict]:
    rows = []
    for count in sizes:
        x = rng.uniform(0, 1, (count, D_IN))
        y = truth(x)
        queries = rng.uniform(0.05, 0.95, (1000, D_IN))
        cov = np.zeros((1000, D_IN, D_IN))
        cov[:, np.arange(D_IN), np.arange(D_IN)] = rng.uniform(1e-4, 2e-3, (1000, D_IN))
        ctx = context(np.tile([0.0, 1.0], (D_IN, 1)))
        authors = None
        for expectation in (True, False):
            model = LWRModel(LWRModel.Config(expectation=expectation), ctx)
            start = time.perf_counter()
            model.update(x, y)
            _ = model.kernel_widths  # derive widths and caches
            build = time.perf_counter() - start
            row = {"M": count, "expectation": expectation, "build_ms": build * 1e3,
                   "path": "pruned" if count >= model.config.tree_min_samples else "exact",
                   **measure(model, queries, cov)}  # fmt: skip
            if authors is None:  # the same cost with and without the improvement
                authors = measure_authors(model, x, y, queries, cov)
            row.update(authors)
            if authors["authors_single_min_us"] is not None:
                row["speedup"] = authors["authors_single_min_us"] / row["single_min_us"]
            else:
                row["speedup"] = None
            mean, _, _ = model.predict(queries[:200], cov[:200])
            row["mae_vs_truth"] = float(np.abs(mean - truth(queries[:200])).mean())
            rows.append(row)
            print(_speed_line(row), flush=True)
    return rows


def measure(model: LWRModel, queries, cov) -> dict:
    """Single queries (bench variances and 0.01·I) and batches of 1000: min and median."""
    count = model.sample_count
    iso = np.broadcast_to(ISOTROPIC_VAR * np.eye(D_IN), cov.shape)
    model.predict(queries[:1], cov[:1])  # warm-up (builds the trees of large memories)
    model.predict(queries[:1], iso[:1])
    singles = 300 if count < 100000 else 200
    out = {}
    for name, variances in (("single", cov), ("single_iso", iso)):
        times = []
        for i in range(singles):
            mean, var = queries[i : i + 1], variances[i : i + 1]
            start = time.perf_counter()
            model.predict(mean, var)
            times.append(time.perf_counter() - start)
        out[f"{name}_min_us"] = min(times) * 1e6
        out[f"{name}_median_us"] = float(np.median(times)) * 1e6
    out["single_repeats"] = singles
    repeats = 15 if count <= 1000 else (5 if count <= 10000 else 3)
    low, mid = timings(lambda: model.predict(queries, cov), repeats)
    out.update(batch1000_min_ms=low * 1e3, batch1000_median_ms=mid * 1e3,
               batch_repeats=repeats)  # fmt: skip
    return out


def measure_authors(model: LWRModel, x, y, queries, cov) -> dict:
    """One query at a time by the authors' approach, on the model's samples and widths."""
    count = len(x)
    if count > 10000:  # its dense M × M weight matrix would not fit in memory
        return {"authors_single_min_us": None, "authors_single_median_us": None,
                "authors_repeats": 0}  # fmt: skip
    # Bounds [0, 1]: scaled units are input units, so the model's widths are the authors'.
    assert np.array_equal(model.input_scale, np.ones(D_IN))
    baseline = AuthorsLWR(x, y, model.kernel_widths)
    repeats = {100: 30, 1000: 10}.get(count, 2)
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        baseline.predict(queries[i], cov[i])
        times.append(time.perf_counter() - start)
    return {"authors_single_min_us": min(times) * 1e6,
            "authors_single_median_us": float(np.median(times)) * 1e6,
            "authors_repeats": repeats}  # fmt: skip


def _speed_line(r: dict) -> str:
    authors = r["authors_single_min_us"]
    authors_text = f"{authors:11.0f}" if authors is not None else f"{'—':>11}"
    speedup = f"{r['speedup']:6.0f}x" if r["speedup"] is not None else f"{'—':>7}"
    return (f"| {r['M']:>7} | {'on ' if r['expectation'] else 'off'} | {r['path']:>6} | "
            f"{r['build_ms']:9.1f} | {r['single_min_us']:6.0f} / {r['single_median_us']:6.0f} | "
            f"{r['single_iso_min_us']:6.0f} / {r['single_iso_median_us']:6.0f} | "
            f"{r['batch1000_min_ms']:6.1f} / {r['batch1000_median_ms']:6.1f} | "
            f"{authors_text} | {speedup} |")  # fmt: skip


def growth(rows: list[dict]) -> list[dict]:
    """Log-log slope of cost against M between consecutive sizes (1 = linear)."""
    out = []
    for expectation in (True, False):
        sub = [r for r in rows if r["expectation"] == expectation]
        for a, b in zip(sub, sub[1:], strict=False):
            ratio = math.log(b["M"] / a["M"])
            out.append({
                "expectation": expectation, "from": a["M"], "to": b["M"],
                "single_slope": math.log(b["single_min_us"] / a["single_min_us"]) / ratio,
                "batch_slope": math.log(b["batch1000_min_ms"] / a["batch1000_min_ms"]) / ratio,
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
    print(
        "| M | ex | path | build ms | single µs min / median | single, 0.01·I µs | "
        "batch of 1000 ms | authors' single µs (min) | speed-up (min/min) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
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
