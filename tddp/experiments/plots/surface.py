"""Fig. 10: J surfaces, one panel per condition, on one colour scale."""

from __future__ import annotations

import textwrap
import warnings
from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tddp.core.errors import TddpError
from tddp.experiments.plots.estimate import (
    default_surface,
    estimate_surface,
    surface_database,
    task_of,
)
from tddp.experiments.plots.results import conditions_of


def surface_figure(directory, experiment, results, surface=None) -> plt.Figure | None:
    spec = dict(experiment.get("plots", {}).get("surface") or {})
    spec.update(surface or {})
    conditions = spec.get("conditions") or conditions_of(experiment, results)
    trial = spec.get("trial", 0)
    chosen = [r for c in conditions for r in results if r["condition"] == c and r["trial"] == trial]
    if not chosen:
        chosen = [
            next(r for r in results if r["condition"] == c)
            for c in conditions
            if any(r["condition"] == c for r in results)
        ]
    if not chosen:
        return None
    if "stage" not in spec or "x" not in spec or "y" not in spec:
        default = default_surface(task_of(chosen[0]))
        if default is None:
            return None
        spec = {**default, **spec}
    estimates = []
    for result in chosen:
        try:
            database = surface_database(Path(directory), result)
            data = estimate_surface(
                result, database, spec["stage"], spec["x"], spec["y"], spec.get("grid", 25)
            )
        except TddpError as error:  # e.g. too few episodes for a learned model to predict
            warnings.warn(
                f"surface of {result['condition']} (trial {result['trial']}) not drawn: {error}",
                stacklevel=2,
            )
            continue
        estimates.append((result, data))
    if not estimates:
        return None
    finite = np.concatenate([d["value"][np.isfinite(d["value"])] for _, d in estimates])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if high <= low:
        low, high = low - 0.5, high + 0.5
    levels = np.linspace(low, high, 21)  # one colour scale across the panels
    # The other inputs are held at each trial's sample medians: once above the panels
    # when they agree (to 3 digits), else above each panel.
    same = len({_held(d["fixed"], 10_000) for _, d in estimates}) == 1
    columns = 1 if len(estimates) == 1 else 2
    rows = -(-len(estimates) // columns)
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(5.0 * columns + 1.2, 4.2 * rows + 1.4),
        squeeze=False,
        layout="constrained",
    )
    for axis, (result, data) in zip(axes.ravel(), estimates, strict=False):
        mesh = axis.contourf(
            data["x"], data["y"], data["value"], levels=levels, cmap="viridis", extend="neither"
        )
        axis.scatter(
            data["points"][:, 0], data["points"][:, 1], s=6, c="white", edgecolors="black",
            linewidths=0.3, label="observed samples (the trial's episodes)",
        )  # fmt: skip
        axis.set_xlabel(spec["x"].replace(":", " "))
        axis.set_ylabel(spec["y"].replace(":", " "))
        axis.set_xlim(data["x"][0], data["x"][-1])
        axis.set_ylim(data["y"][0], data["y"][-1])
        axis.set_title(f"{result['condition']} (trial {result['trial']})", fontsize="medium")
        if not same:
            axis.set_title(_held(data["fixed"], 60), fontsize="x-small", loc="left", pad=18)
    for axis in axes.ravel()[len(estimates) :]:
        axis.remove()
    figure.legend(
        *axes.ravel()[0].get_legend_handles_labels(), loc="outside lower left", fontsize="small"
    )
    panels = axes.ravel()[: len(estimates)].tolist()
    figure.colorbar(mesh, ax=panels, label=f"estimated J at {spec['stage']}")
    title = f"{experiment['name']}: estimated J at {spec['stage']} (axes in the task's units)"
    if same:
        title += "\n" + _held(estimates[0][1]["fixed"], 110)
    figure.suptitle(title, fontsize="medium")
    return figure


def _held(fixed: Mapping[str, float], width: int) -> str:
    """The held-fixed inputs as wrapped text: ``held at the samples' medians: a = 1, ...``."""
    if not fixed:
        return "nothing else held fixed"
    text = "held at the samples' medians: " + ", ".join(f"{k} = {v:.3g}" for k, v in fixed.items())
    return "\n".join(textwrap.wrap(text, width))
