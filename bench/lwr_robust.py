"""Benchmark of the ``lwr`` option ``robust: bisquare``: accuracy under gross outliers, cost.

    python bench/lwr_robust.py [--quick]     (--quick: M ≤ 1 000 for the costs)

Prints tables and writes bench/results/lwr_robust.json.

- Accuracy: a smooth map of 2 inputs (2 outputs), 600 samples with noise 0.02, 7 % of
  them with 0.5–2 (random sign) added to output 0; the mean absolute error of 400 clean
  queries against the truth, over the error of the same model trained on the clean
  samples (5 seeds), with the option off and on; the same in 7-D (3 000 samples). Also
  Fig. 3's error (docs/scripts/fig3.py) off and on.
- Cost, D_in = 7, D_out = 5, inputs uniform in the unit cube, at M = 10², 10³, 10⁴: one
  query (variance 0.001·I, minimum and median of 200), a batch of 1000 (minimum of 3),
  and the updates: M/4 samples added one at a time, each followed by a query, which
  spans at least one refit of the robustness weights (growth 1.25); the amortised time
  per sample, the slowest one (the refit) and the median one are reported.

BLAS runs on one thread (unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS say otherwise).
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from tddp.plugins.models.lwr import LWRModel  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "lwr_robust.json"
OPTIONS = {"off": {}, "on": {"robust": "bisquare"}}


def smooth(x: np.ndarray) -> np.ndarray:
    return np.c_[np.sin(3 * x[:, 0]) * np.cos(2 * x[:, 1]), x[:, 0] * x[:, 1]]


def smooth7(x: np.ndarray) -> np.ndarray:
    w = np.random.default_rng(99).standard_normal((7, 2)) / 2
    return np.c_[np.sin(2 * x @ w[:, 0]), np.tanh(x @ w[:, 1])]


def trained(x, y, options) -> LWRModel:
    model = LWRModel(LWRModel.Config(**options))
    model.update(x, y)
    return model


def mae_ratios(seed: int, truth, dim: int, count: int) -> dict:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (count, dim))
    y = truth(x) + 0.02 * rng.standard_normal((count, 2))
    hit = rng.random(count) < 0.07
    dirty = y.copy()
    dirty[hit, 0] += rng.uniform(0.5, 2.0, hit.sum()) * rng.choice([-1.0, 1.0], hit.sum())
    q = rng.uniform(-0.9, 0.9, (400, dim))
    zero = np.zeros((400, dim, dim))
    out = {}
    for name, options in OPTIONS.items():
        clean = np.abs(trained(x, y, options).predict(q, zero)[0] - truth(q)).mean()
        fouled = np.abs(trained(x, dirty, options).predict(q, zero)[0] - truth(q)).mean()
        out[name] = {"clean_mae": float(clean), "outlier_mae": float(fouled),
                     "ratio": float(fouled / clean)}  # fmt: skip
    return out


def fig3_errors() -> dict:
    spec = importlib.util.spec_from_file_location("fig3", ROOT / "docs" / "scripts" / "fig3.py")
    fig3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fig3)
    config, out = LWRModel.Config, {}
    for name, options in OPTIONS.items():
        fig3.LWRModel.Config = lambda options=options, **k: config(**options, **k)
        c = fig3.curves(points=101, draws=4000)
        out[name] = float(np.abs(c["lwr"] - c["sampling"]).mean())
    fig3.LWRModel.Config = config
    return out


def costs(count: int, options: dict, rng) -> dict:
    x = rng.uniform(0, 1, (count + count // 4, 7))
    w = rng.standard_normal((7, 5))
    y = np.sin(x @ w)
    y[rng.random(len(y)) < 0.07, 0] += 1.0
    model = trained(x[:count], y[:count], options)
    cov = np.broadcast_to(0.001 * np.eye(7), (1, 7, 7))
    q = rng.uniform(0.1, 0.9, (200, 7))
    model.predict(q[:1], cov)  # derived state, compiled kernels
    single = []
    for row in q:
        start = time.perf_counter()
        model.predict(row[None, :], cov)
        single.append(time.perf_counter() - start)
    batch_q = rng.uniform(0.1, 0.9, (1000, 7))
    batch_cov = np.broadcast_to(0.001 * np.eye(7), (1000, 7, 7))
    batch = []
    for _ in range(3):
        start = time.perf_counter()
        model.predict(batch_q, batch_cov)
        batch.append(time.perf_counter() - start)
    updates = []
    for j in range(count, len(x)):
        start = time.perf_counter()
        model.update(x[j], y[j])
        model.predict(q[:1], cov)  # the derived state (and robustness weights) brought up
        updates.append(time.perf_counter() - start)
    updates = np.array(updates)
    return {"single_us_min": 1e6 * min(single), "single_us_median": 1e6 * float(np.median(single)),
            "batch_ms_min": 1e3 * min(batch), "update_ms_mean": 1e3 * float(updates.mean()),
            "update_ms_median": 1e3 * float(np.median(updates)),
            "update_ms_max": 1e3 * float(updates.max()), "updates": len(updates)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="costs at M ≤ 1000 only")
    args = parser.parse_args()
    result = {"machine": platform.machine(), "load": os.getloadavg()[0], "accuracy": {}}
    print("| data | seed | robust | clean MAE | MAE with 7 % outliers | ratio |")
    print("|---|---|---|---|---|---|")
    for label, truth, dim, count in (("2-D", smooth, 2, 600), ("7-D", smooth7, 7, 3000)):
        rows = [mae_ratios(seed, truth, dim, count) for seed in range(5)]
        result["accuracy"][label] = rows
        for seed, row in enumerate(rows):
            for name in OPTIONS:
                r = row[name]
                print(f"| {label} | {seed} | {name} | {r['clean_mae']:.4f} | "
                      f"{r['outlier_mae']:.4f} | {r['ratio']:.2f} |")  # fmt: skip
    for label, rows in result["accuracy"].items():
        for name in OPTIONS:
            ratios = [row[name]["ratio"] for row in rows]
            print(f"{label} robust {name}: ratio mean {np.mean(ratios):.2f}, "
                  f"range {min(ratios):.2f}–{max(ratios):.2f}")  # fmt: skip
    result["fig3"] = fig3_errors()
    print(f"Fig. 3 MAE to sampling: off {result['fig3']['off']:.4f}, "
          f"on {result['fig3']['on']:.4f}")  # fmt: skip
    result["costs"] = []
    print()
    print("| M | robust | single query µs min / median | batch of 1000 ms | update ms "
          "mean / median / max (over M/4) |")  # fmt: skip
    print("|---|---|---|---|---|")
    for count in (100, 1000) if args.quick else (100, 1000, 10_000):
        for name, options in OPTIONS.items():
            c = costs(count, options, np.random.default_rng(count))
            result["costs"].append({"M": count, "robust": name, **c})
            print(f"| {count} | {name} | {c['single_us_min']:.0f} / {c['single_us_median']:.0f}"
                  f" | {c['batch_ms_min']:.1f} | {c['update_ms_mean']:.2f} / "
                  f"{c['update_ms_median']:.2f} / {c['update_ms_max']:.0f} |")  # fmt: skip
    result["load_end"] = os.getloadavg()[0]
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=1))
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
