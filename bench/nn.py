"""Benchmark of the ``nn`` model against ``lwr``, side by side in one run.

    python bench/nn.py            # M up to 100 000 (about 10 minutes on 2 busy cores)
    python bench/nn.py --quick    # M up to 1 000, short training (a smoke test only)

Accuracy and calibration (table ``nn-accuracy``):

- Fig. 3's data: 50 noiseless samples of the step f(x) = [|x| < 0.5] on [−1, 1]; 201
  queries x̄ with input variance 0.02. MAE of the predicted mean against E[f(x)] (Monte
  Carlo, 20 000 draws per x̄); coverage = fraction of the draws f(x), x ~ N(x̄, 0.02),
  inside the predicted 95 % interval μ ± 1.96 σ (402 000 intervals).
- A synthetic 7-D -> 5-D process (the function of bench/lwr.py, inputs uniform in the
  unit cube, bounds [0, 1]) with Gaussian output noise of standard deviation 0.05, at
  M = 10², 10³, 10⁴, 10⁵ samples. 1000 test points: MAE against the noiseless function;
  coverage of the noisy test outputs by μ ± 1.96 σ per output (5000 intervals).

Every nn model here is trained in one round after all M samples arrived
(``min_samples = train_every = M``) of ``steps`` Adam steps on minibatches of 64: the
training budget of each row is in its ``steps`` column.

Speed (table ``nn-speed``), at the same M for both models, in the same run: a batch of
1000 predictions with Jacobians (each query with its own diagonal input covariance),
one query, and one on-line update (one new sample) followed by one query (lwr defers its
work to that query; nn trains in the update: one round of its default 100 steps). Times
are the best of 5 (batch), 50 (query) or 20 (update): the least disturbed by other load
on a shared machine, each update a different sample of the same cost; nn's first call of a new
batch shape compiles (JAX's jit), which is excluded here; it is part of ``fit+predict s``.
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _table import report  # noqa: E402

from tddp.core.graph import ProcessContext  # noqa: E402
from tddp.plugins.models.lwr import LWRModel  # noqa: E402
from tddp.plugins.models.nn import NNModel  # noqa: E402

D_IN, D_OUT = 7, 5
NOISE = 0.05
Z95 = 1.959964
ROOT = Path(__file__).resolve().parents[1]


def truth(x: np.ndarray) -> np.ndarray:
    w = np.random.default_rng(0).standard_normal((D_IN, D_OUT))
    return np.sin(2.0 * x @ w) + 0.1 * (x @ w) ** 2


def context(dim: int, out: int, low: float, high: float) -> ProcessContext:
    return ProcessContext(
        name="bench", inputs=("a",), output="b",
        input_names=tuple(f"x{i}" for i in range(dim)),
        output_names=tuple(f"y{i}" for i in range(out)),
        input_bounds=np.tile([low, high], (dim, 1)), output_bounds=np.full((out, 2), np.nan),
        state_dim=dim, action_dim=0,
    )  # fmt: skip


def nn_model(ctx, count: int, steps: int, **options) -> NNModel:
    cfg = NNModel.Config(
        min_samples=count, train_every=count, steps_per_round=steps, batch_size=64, **options
    )
    return NNModel(cfg, ctx)


def coverage(mean, cov, y) -> tuple[float, int]:
    """Fraction of y inside μ ± 1.96 σ per output, and the number of intervals."""
    sigma = np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))
    inside = np.abs(y - mean) <= Z95 * sigma
    return float(inside.mean()), inside.size


def wilson(rate: float, count: int) -> str:
    """Wilson 95 % interval of a rate observed over ``count`` trials, as 'low–high'."""
    z2 = Z95**2
    centre = (rate + z2 / (2 * count)) / (1 + z2 / count)
    half = Z95 * np.sqrt(rate * (1 - rate) / count + z2 / (4 * count**2)) / (1 + z2 / count)
    return f"{centre - half:.3f}–{centre + half:.3f}"


def fig3_rows(steps: int) -> list[list]:
    spec = importlib.util.spec_from_file_location("fig3", ROOT / "docs" / "scripts" / "fig3.py")
    fig3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fig3)
    c = fig3.curves()
    rng = np.random.default_rng(1)
    grid = c["x"]
    draws = grid[:, None] + np.sqrt(fig3.VARIANCE) * rng.standard_normal((len(grid), 2000))
    outputs = fig3.step(draws)
    x, y = c["train_x"][:, None], c["train_y"][:, None]
    ctx = context(1, 1, -1.0, 1.0)
    models = {
        "lwr": LWRModel(LWRModel.Config(), ctx),
        "nn": nn_model(ctx, len(x), steps),
        "nn E=5": nn_model(ctx, len(x), steps, ensemble=5),
    }
    rows = []
    cov = np.full((len(grid), 1, 1), fig3.VARIANCE)
    for name, model in models.items():
        began = time.perf_counter()
        model.update(x, y)
        mean, out_cov, _ = model.predict(grid[:, None], cov)
        fit = time.perf_counter() - began
        inside = np.abs(outputs - mean) <= Z95 * np.sqrt(np.maximum(out_cov[:, :, 0], 0.0))
        mae = float(np.abs(mean[:, 0] - c["sampling"]).mean())
        steps_used = "-" if name == "lwr" else steps
        rate = float(inside.mean())
        rows.append(["fig3", 50, name, steps_used, mae, rate, wilson(rate, inside.size), fit])
    return rows


def synthetic(count: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, (count, D_IN))
    return x, truth(x) + NOISE * rng.standard_normal((count, D_OUT))


def budget(count: int, quick: bool) -> int:
    """Adam steps for M samples: about 20 epochs at batch 64, from 3000 to 20 000 steps."""
    if quick:
        return 500
    return int(np.clip(20 * count // 64, 3000, 20000))


def timed(fn, repeats: int, best: bool) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times) if best else statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="M up to 1000, short training")
    args = parser.parse_args()
    sizes = [100, 1000] if args.quick else [100, 1000, 10_000, 100_000]
    accuracy = fig3_rows(budget(50, args.quick))
    speed = []
    ctx = context(D_IN, D_OUT, 0.0, 1.0)
    x_test, y_test = synthetic(1000, seed=99)
    clean = truth(x_test)
    rng = np.random.default_rng(7)
    batch_x = rng.uniform(0.0, 1.0, (1000, D_IN))
    batch_cov = np.einsum("bi,ij->bij", rng.uniform(0, 0.01, (1000, D_IN)), np.eye(D_IN))
    for count in sizes:
        x, y = synthetic(count, seed=count)
        steps = budget(count, args.quick)
        models = {
            "lwr": LWRModel(LWRModel.Config(), ctx),
            "nn": nn_model(ctx, count, steps),
            "nn E=5": nn_model(ctx, count, steps, ensemble=5),
        }
        for name, model in models.items():
            began = time.perf_counter()
            model.update(x, y)
            mean, cov, _ = model.predict(x_test)
            fit = time.perf_counter() - began
            mae = float(np.abs(mean - clean).mean())
            steps_used = "-" if name == "lwr" else steps
            rate, intervals = coverage(mean, cov, y_test)
            ci = wilson(rate, intervals)
            accuracy.append(["7-D", count, name, steps_used, mae, rate, ci, fit])
            print(f"  M={count} {name}: MAE {mae:.4f}, fit+predict {fit:.1f} s", flush=True)
            speed.append([count, name, *speeds(model, ctx, x, y, count, batch_x, batch_cov)])
    report(
        "nn-accuracy",
        ["data", "M", "model", "steps", "MAE", "coverage 95%", "Wilson 95% CI", "fit+predict s"],
        accuracy,
        {"noise_std": NOISE, "test_points": 1000, "quick": args.quick},
    )
    print()
    report(
        "nn-speed",
        ["M", "model", "batch 1000 ms", "query ms", "update+query ms"],
        speed,
        {"quick": args.quick},
    )


def speeds(model, ctx, x, y, count, batch_x, batch_cov) -> list[float]:
    """Batch, single-query and on-line update times (ms)."""
    model.predict(batch_x, batch_cov)  # nn compiles a new batch shape on its first call
    batch = timed(lambda: model.predict(batch_x, batch_cov), 5, best=True)
    one_x, one_cov = batch_x[:1], batch_cov[:1]
    model.predict(one_x, one_cov)
    query = timed(lambda: model.predict(one_x, one_cov), 50, best=True)
    if isinstance(model, NNModel):  # the on-line configuration: a round per new sample
        online = NNModel(
            NNModel.Config(min_samples=count, ensemble=model.config.ensemble, train_every=1), ctx
        )
        online.update(x, y)  # one round at M (compiles); every later sample is one round
    else:
        online = model
    extra = np.random.default_rng(3).uniform(0.0, 1.0, (21, D_IN))
    extra_y = truth(extra)
    online.update(extra[0], extra_y[0])
    online.predict(one_x, one_cov)
    rows = iter(range(1, 21))

    def step():
        i = next(rows)
        online.update(extra[i], extra_y[i])
        online.predict(one_x, one_cov)

    update = timed(step, 20, best=True)
    return [1e3 * batch, 1e3 * query, 1e3 * update]


if __name__ == "__main__":
    main()
