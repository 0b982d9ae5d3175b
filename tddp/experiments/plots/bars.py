"""Fig. 7: the bars of an off-line experiment."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from tddp.experiments.plots.results import conditions_of


def bars_figure(experiment, results) -> plt.Figure:
    conditions = conditions_of(experiment, results)
    sets = list(experiment["offline"]["model_sets"])
    figure, axes = plt.subplots(2, 1, figsize=(max(6.0, 1.1 * len(conditions) + 2), 7.5))
    width = 0.8 / len(sets)
    for row, (what, label) in enumerate(
        (("reward", "reward"), ("plan_seconds", "planning time per episode [s]"))
    ):
        axis = axes[row]
        for k, name in enumerate(sets):
            means, lows, highs = [], [], []
            for condition in conditions:
                values = [
                    e[what]
                    for r in results
                    if r["condition"] == condition
                    for e in r["model_sets"][name]["episodes"]
                    if e[what] is not None
                ]
                values = values or [np.nan]
                means.append(np.mean(values))
                lows.append(np.min(values))
                highs.append(np.max(values))
            where = np.arange(len(conditions)) + (k - (len(sets) - 1) / 2) * width
            means, lows, highs = map(np.asarray, (means, lows, highs))
            axis.bar(where, means, width, label=name, alpha=0.85)
            axis.errorbar(
                where,
                means,
                yerr=[means - lows, highs - means],
                fmt="none",
                ecolor="black",
                capsize=3,
                linewidth=1,
            )
        axis.set_xticks(np.arange(len(conditions)), conditions, rotation=30, ha="right")
        axis.set_xlabel("condition")
        axis.set_ylabel(label)
        axis.grid(axis="y", alpha=0.3)
        axis.legend(fontsize="small")
    trials = len({r["trial"] for r in results})
    over = f"over the test episodes of {trials} trial{'s' if trials != 1 else ''}"
    axes[0].set_title(f"(a) reward per episode — mean, min and max {over}")
    axes[1].set_title(f"(b) planning time per episode — mean, min and max {over}")
    figure.suptitle(experiment["name"])
    figure.tight_layout()
    return figure
