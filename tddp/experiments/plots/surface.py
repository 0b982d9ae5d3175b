"""Fig. 10: J surfaces, one panel per condition, on one colour scale."""

from __future__ import annotations

import textwrap
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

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
    """J over two dimensions of a stage: one panel per condition and trial, one colour scale.

    ``surface`` (over the experiment's ``plots.surface``) chooses ``stage``, ``x``, ``y``,
    ``conditions`` and the trials: ``trials: [0, 1, 2]`` or ``"all"`` draws one row per
    trial and one column per condition; ``trial: N`` (default 0) one trial, its panels
    in rows of two.
    """
    spec = dict(experiment.get("plots", {}).get("surface") or {})
    spec.update(surface or {})
    conditions = spec.get("conditions") or conditions_of(experiment, results)
    chosen = _chosen(spec, conditions, results)
    if not chosen:
        return None
    if "stage" not in spec or "x" not in spec or "y" not in spec:
        default = default_surface(task_of(chosen[0]))
        if default is None:
            return None
        spec = {**default, **spec}
    estimates = _estimates(Path(directory), chosen, spec)
    if not estimates:
        return None
    levels = _levels(estimates)
    # The other inputs are held at each trial's sample medians: once above the panels
    # when they agree (to 3 digits), else above each panel.
    same = len({_held(d["fixed"], d["units"], 10_000) for _, d in estimates}) == 1
    rows, columns, place = _layout(estimates, conditions)
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(4.6 * columns + 1.4, 4.0 * rows + 1.6),
        squeeze=False,
        layout="constrained",
    )
    used = set()
    for result, data in estimates:
        slot = place[(result["condition"], result["trial"])]
        used.add(slot)
        mesh = _panel(axes.ravel()[slot], result, data, levels, same)
    for slot, axis in enumerate(axes.ravel()):
        if slot not in used:
            axis.remove()
    panels = [axes.ravel()[slot] for slot in sorted(used)]
    _annotate(figure, panels, mesh, experiment, spec, estimates, same)
    return figure


def _chosen(spec: Mapping[str, Any], conditions, results) -> list[Mapping[str, Any]]:
    """The results drawn: the trials asked for of every condition drawn, in panel order."""
    present = sorted({r["trial"] for r in results})
    wanted = spec.get("trials")
    trials = present if wanted == "all" else list(wanted) if wanted else [spec.get("trial") or 0]
    chosen = [
        r for n in trials for c in conditions for r in results
        if r["condition"] == c and r["trial"] == n
    ]  # fmt: skip
    if not chosen and not wanted:  # the one trial asked for is not complete: each's first
        chosen = [
            next(r for r in results if r["condition"] == c)
            for c in conditions
            if any(r["condition"] == c for r in results)
        ]
    return chosen


def _estimates(directory: Path, chosen, spec: Mapping[str, Any]) -> list[tuple[Any, dict]]:
    """``(result, estimate_surface data)`` of every chosen trial whose surface can be drawn;
    a warning names each one that cannot."""
    estimates = []
    for result in chosen:
        try:
            database = surface_database(directory, result)
            data = estimate_surface(
                result, database, spec["stage"], spec["x"], spec["y"], spec.get("grid") or 25
            )
        except TddpError as error:  # e.g. too few episodes for a learned model to predict
            warnings.warn(
                f"surface of {result['condition']} (trial {result['trial']}) not drawn: {error}",
                stacklevel=3,
            )
            continue
        estimates.append((result, data))
    return estimates


def _levels(estimates) -> np.ndarray:
    """The contour levels of one colour scale across the panels: 21 over every finite J."""
    finite = np.concatenate([d["value"][np.isfinite(d["value"])] for _, d in estimates])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if high <= low:
        low, high = low - 0.5, high + 0.5
    return np.linspace(low, high, 21)


def _layout(estimates, conditions) -> tuple[int, int, dict[tuple[str, int], int]]:
    """Rows, columns and each panel's slot: a row per trial and a column per condition
    when several trials are drawn, else the panels in rows of two."""
    if len({r["trial"] for r, _ in estimates}) > 1:
        drawn = [c for c in conditions if any(r["condition"] == c for r, _ in estimates)]
        row_of = {n: k for k, n in enumerate(sorted({r["trial"] for r, _ in estimates}))}
        rows, columns = len(row_of), len(drawn)
        place = {(r["condition"], r["trial"]): row_of[r["trial"]] * columns + drawn.index(
            r["condition"]) for r, _ in estimates}  # fmt: skip
    else:
        columns = 1 if len(estimates) == 1 else 2
        rows = -(-len(estimates) // columns)
        place = {(r["condition"], r["trial"]): k for k, (r, _) in enumerate(estimates)}
    return rows, columns, place


def _panel(axis, result, data, levels, same: bool):
    """One condition and trial's surface with its samples; returns the contour set."""
    mesh = axis.contourf(
        data["x"], data["y"], data["value"], levels=levels, cmap="viridis", extend="neither"
    )
    axis.scatter(
        data["points"][:, 0], data["points"][:, 1], s=6, c="white", edgecolors="black",
        linewidths=0.3, label="observed samples: one per episode of the trial",
    )  # fmt: skip
    axis.set_xlabel(data["labels"][0])
    axis.set_ylabel(data["labels"][1])
    axis.set_xlim(data["x"][0], data["x"][-1])
    axis.set_ylim(data["y"][0], data["y"][-1])
    axis.set_title(f"{result['condition']} (trial {result['trial']})", fontsize="medium")
    if not same:
        axis.set_title(_held(data["fixed"], data["units"], 60), fontsize="x-small",
                       loc="left", pad=18)  # fmt: skip
    return mesh


def _annotate(figure, panels, mesh, experiment, spec, estimates, same: bool) -> None:
    """The legend of the samples, the colour bar and the title (with what is held)."""
    figure.legend(
        *panels[0].get_legend_handles_labels(), loc="outside lower left", fontsize="small"
    )
    figure.colorbar(mesh, ax=panels, label=f"estimated J at {spec['stage']} (one scale for all)")
    title = (
        f"{experiment['name']}: estimated J at {spec['stage']}, models from each trial's episodes"
    )
    if same:
        title += "\n" + _held(estimates[0][1]["fixed"], estimates[0][1]["units"], 110)
    figure.suptitle(title, fontsize="medium")


def _held(fixed: Mapping[str, float], units: Mapping[str, str], width: int) -> str:
    """The held-fixed inputs as wrapped text: ``held at the samples' medians: a = 1 m, ...``."""
    if not fixed:
        return "nothing else held fixed"
    values = [f"{k} = {v:.3g}" + (f" {units[k]}" if units.get(k) else "") for k, v in fixed.items()]
    text = "held at the samples' medians: " + ", ".join(values)
    return "\n".join(textwrap.wrap(text, width))
