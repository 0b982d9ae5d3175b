"""Reproduce the paper's Fig. 3: three ways to compute E[f(x)] for a step function.

f(x) = 1 if |x| < 0.5 else 0; x ~ N(x̄, 0.02). The curves, over x̄ in [−1, 1]:

1. sampling: Monte-Carlo average of f over draws of x;
2. Taylor: the numeric second-order expansion of Eq. (3), window √0.02;
3. LWR: the ``lwr`` model trained on 50 noiseless samples of f, queried with the
   input variance 0.02 (the expectation improvement of Sec. III-B);

plus, for reference, LWR queried without the improvement (NoLWRex).

Run ``python docs/scripts/fig3.py`` to write docs/figures/fig3-expectation.png.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tddp.plugins.models.lwr import LWRModel

VARIANCE = 0.02
SAMPLES = 50
OUTPUT = Path(__file__).resolve().parents[1] / "figures" / "fig3-expectation.png"


def step(x: np.ndarray) -> np.ndarray:
    return (np.abs(x) < 0.5).astype(float)


def curves(points: int = 201, draws: int = 20000, seed: int = 0) -> dict[str, np.ndarray]:
    """x̄ and the E[f] curves (each (points,)), plus the training samples."""
    rng = np.random.default_rng(seed)
    grid = np.linspace(-1.0, 1.0, points)
    sigma = np.sqrt(VARIANCE)
    draws_x = grid[:, None] + sigma * rng.standard_normal((points, draws))
    sampling = step(draws_x).mean(axis=1)
    window = sigma  # Eq. (3): E = f(x̄) + Tr(A Σ), A = f''/2 from central differences
    second = (step(grid + window) - 2.0 * step(grid) + step(grid - window)) / window**2
    taylor = step(grid) + 0.5 * second * VARIANCE
    train_x = rng.uniform(-1.0, 1.0, SAMPLES)
    curves_out = {
        "x": grid,
        "sampling": sampling,
        "taylor": taylor,
        "train_x": train_x,
        "train_y": step(train_x),
    }
    for name, expectation in (("lwr", True), ("lwr_noex", False)):
        model = LWRModel(LWRModel.Config(expectation=expectation))
        model.update(train_x[:, None], step(train_x)[:, None])
        cov = np.full((points, 1, 1), VARIANCE)
        mean, _, _ = model.predict(grid[:, None], cov)
        curves_out[name] = mean[:, 0]
    curves_out["lwr_point"] = model.predict(grid[:, None], np.zeros_like(cov))[0][:, 0]
    return curves_out


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = curves()
    mae = {k: float(np.abs(c[k] - c["sampling"]).mean()) for k in ("taylor", "lwr", "lwr_noex")}
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(c["x"], c["lwr_point"], color="0.6", lw=1, label="LWR prediction f(x̄)")
    ax.plot(c["x"], c["sampling"], color="k", lw=2.5, label="E[f] sampling")
    ax.plot(
        c["x"],
        c["taylor"],
        "--",
        color="tab:orange",
        label=f"E[f] Taylor, window √0.02 (MAE {mae['taylor']:.3f})",
    )
    ax.plot(
        c["x"],
        c["lwr"],
        color="tab:blue",
        label=f"E[f] LWR with query variance (MAE {mae['lwr']:.3f})",
    )
    ax.plot(
        c["x"],
        c["lwr_noex"],
        ":",
        color="tab:green",
        label=f"E[f] LWR without it, NoLWRex (MAE {mae['lwr_noex']:.3f})",
    )
    ax.plot(c["train_x"], c["train_y"], "o", ms=3, color="tab:red", label="50 samples")
    ax.set_xlabel("x̄  (x ~ N(x̄, 0.02))")
    ax.set_ylabel("f, E[f]")
    ax.set_ylim(-0.1, 1.75)
    ax.legend(fontsize=7, loc="upper center", ncol=2)
    ax.set_title("Fig. 3: E[f(x)] for f = 1 if |x| < 0.5 else 0", fontsize=9)
    fig.tight_layout()
    OUTPUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUTPUT)
    print(f"wrote {OUTPUT}; mean absolute error to sampling: {mae}")


if __name__ == "__main__":
    main()
