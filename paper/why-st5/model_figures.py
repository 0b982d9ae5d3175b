"""The figures of ``models.py``: held-out errors per process, and J at x1 on the grid."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import measures  # noqa: E402
import numpy as np  # noqa: E402
from landscape import HERE  # noqa: E402


def _errorbars(axis, ks, rows, colour, label) -> None:
    mean = np.array([r["mean"] for r in rows])
    err = np.array([[r["mean"] - r["low"], r["high"] - r["mean"]] for r in rows]).T
    axis.errorbar(ks, mean, yerr=err, marker="o", color=colour, capsize=3, label=label)


def draw(data: dict, landscape: dict) -> None:
    """Write models-errors.png/.svg and models-surface.png/.svg into this folder."""
    summary = data["summary"]
    ks = data["ks"]
    names = [n for n in summary["held_out"]["10"] if "->" in n]
    fig, axes = plt.subplots(1, len(names) + 2, figsize=(3.7 * (len(names) + 2), 3.9),
                             layout="constrained")  # fmt: skip
    for axis, name in zip(axes, names, strict=False):
        for model, colour in (("lwr", "C0"), ("constant", "C7")):
            rows = [summary["held_out"][str(k)][name][model] for k in ks]
            label = "LWR" if model == "lwr" else "constant (training mean)"
            _errorbars(axis, ks, rows, colour, label)
        axis.set_title(f"process {name}", fontsize="medium")
        axis.set_ylabel("RMSE / output's SD over the trial\n(mean over its dimensions)")
    starts = {
        "from_x1": ("C0", "J from x1 (the task's models)"),
        "from_x1_clean": ("C3", "J from x1, x1→x2 without pushes"),
        "from_x2": ("C1", "J from the observed x2"),
        "from_x3": ("C2", "J from the observed x3"),
    }
    for axis, metric in zip(axes[len(names) :], ("nrmse", "pearson"), strict=True):
        for start, (colour, label) in starts.items():
            rows = [summary["held_out"][str(k)]["J"][start][metric] for k in ks]
            _errorbars(axis, ks, rows, colour, label)
        axis.set_title("J vs the episode's total reward", fontsize="medium")
        axis.set_ylabel("RMSE / reward's SD" if metric == "nrmse" else "Pearson correlation")
    for axis in axes[: len(names) + 1]:
        axis.axhline(1.0, color="k", lw=0.6, ls=":")
        axis.set_ylim(0.0, 2.7)
    axes[-1].axhline(0.0, color="k", lw=0.6, ls=":")
    axes[-1].set_ylim(-0.3, 1.0)
    for axis in axes:
        axis.set_xlabel("training episodes k (tested on k+1…100)")
        axis.legend(fontsize="x-small")
    fig.suptitle("St5 LWR on held-out episodes: mean over the 10 trials, bootstrap 95 % interval",
                 fontsize="medium")  # fmt: skip
    for suffix in (".png", ".svg"):
        fig.savefig(HERE / f"models-errors{suffix}", dpi=120)
    plt.close(fig)

    rcv = np.array([e["rcv_x"] for e in landscape["summary"]["per_rcv_x"]])
    pour = np.array(landscape["grid"]["pour_x"])
    truth = np.array([e["mean"] for e in landscape["summary"]["per_rcv_x"]])
    line = landscape["summary"]["best_line"]
    fig, axes = plt.subplots(2, 5, figsize=(19, 7.6), sharex=True, sharey=True,
                             layout="constrained")  # fmt: skip
    panels = {(0, 0): ("true mean reward (landscape.json)", truth)}
    for row, (key, what) in enumerate(
        (("surface_values", "the task's models"), ("surface_clean_values", "x1→x2 without pushes"))
    ):
        mean = np.mean([np.array(t[key]) for t in data["trials"]], axis=0)
        panels[(row, 1)] = (f"J, {what}:\nmean over the 10 trials", mean)
        for col, t in enumerate(data["trials"][:3], start=2):
            panels[(row, col)] = (f"J, {what}:\ntrial {t['trial']}", np.array(t[key]))
    axes[1, 0].remove()
    edges_x = np.concatenate([[rcv[0] - (rcv[1] - rcv[0]) / 2], (rcv[1:] + rcv[:-1]) / 2,
                              [rcv[-1] + (rcv[-1] - rcv[-2]) / 2]])  # fmt: skip
    edges_y = np.concatenate([[pour[0] - (pour[1] - pour[0]) / 2], (pour[1:] + pour[:-1]) / 2,
                              [pour[-1] + (pour[-1] - pour[-2]) / 2]])  # fmt: skip
    for (row, col), (title, values) in panels.items():
        axis = axes[row, col]
        mesh = axis.pcolormesh(edges_x, edges_y, values.T, cmap="viridis", vmin=-0.2, vmax=0.4)
        axis.plot(rcv, [measures.best_x(pour, r) for r in values], "w^", ms=5,
                  label="best pour_x per rcv_x")  # fmt: skip
        axis.plot(rcv, line["intercept"] + line["slope"] * rcv, "r--", lw=0.9,
                  label="true best (line fit)")  # fmt: skip
        axis.set_title(title, fontsize="medium")
        axis.set_xlabel("receiver x at x1, rcv_x [m]")
        axis.set_ylabel("pouring x, pour_x [m]")
    axes[0, 0].legend(fontsize="x-small", loc="upper left")
    fixed = landscape["fixed"]
    fig.colorbar(mesh, ax=[axes[rc] for rc in panels], extend="both",
                 label="true reward / estimated J (one scale, clipped to [-0.2, 0.4])")  # fmt: skip
    title = (
        f"True St5 landscape and learned J at x1 on its grid (h_g {fixed['h_g']} m, "
        f"pour_z {fixed['pour_z']} m, rcv_y ±0.05 m averaged)"
    )
    fig.suptitle(title, fontsize="medium")
    for suffix in (".png", ".svg"):
        fig.savefig(HERE / f"models-surface{suffix}", dpi=120)
    plt.close(fig)
