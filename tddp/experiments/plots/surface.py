"""Fig. 10: J surfaces, one panel per condition, one colour scale per quantity.

A condition's J is the quantity its task's ``evaluation`` defines: Σ E[R] (``sum``,
Eq. 1) or the upper confidence bound Σ (E[R] + f_UCB √var[R]) (``ucb``, Eq. 2). Panels
of the same quantity share one colour scale and one labelled colour bar (ticks from
matplotlib's ``MaxNLocator``); a panel of another quantity gets its own, since its
values do not compare. The inputs held at the samples' medians are written once below
the panels (when every trial holds the same) or below each panel, wrapped between terms.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from tddp.core.errors import TddpError
from tddp.experiments.plots.estimate import (
    default_surface,
    estimate_surface,
    surface_database,
    task_of,
)
from tddp.experiments.plots.results import conditions_of

#: The steps of the colour scales' levels and ticks: 1, 2, 2.5 or 5 times a power of 10.
ROUND_STEPS = [1, 2, 2.5, 5, 10]


def surface_figure(directory, experiment, results, surface=None) -> plt.Figure | None:
    """J over two dimensions of a stage: one panel per condition and trial, one colour
    scale per quantity (`quantity_of`).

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
    quantities = {quantity_of(r) for r, _ in estimates}
    levels = {q: _levels([e for e in estimates if quantity_of(e[0]) == q]) for q in quantities}
    # The other inputs are held at each trial's sample medians: once below the panels
    # when they agree (to 3 digits), else below each panel.
    same = len({_held(d["fixed"], d["units"], 10_000) for _, d in estimates}) == 1
    rows, columns, place = _layout(estimates, conditions)
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(4.6 * columns + 1.4, 4.0 * rows + 1.6),
        squeeze=False,
        layout="constrained",
    )
    drawn: dict[str, list] = {}  # quantity -> [(slot, contour set)]
    for result, data in estimates:
        slot = place[(result["condition"], result["trial"])]
        quantity = quantity_of(result)
        mesh = _panel(axes.ravel()[slot], result, data, levels[quantity], same)
        drawn.setdefault(quantity, []).append((slot, mesh))
    used = {slot for meshes in drawn.values() for slot, _ in meshes}
    for slot, axis in enumerate(axes.ravel()):
        if slot not in used:
            axis.remove()
    panels = [axes.ravel()[slot] for slot in sorted(used)]
    _annotate(figure, panels, experiment, spec, estimates, same)
    for quantity, meshes in drawn.items():
        _colour_bar(figure, [axes.ravel()[slot] for slot, _ in meshes], meshes[0][1],
                    spec["stage"], quantity, len(drawn) > 1)  # fmt: skip
    return figure


def quantity_of(result: Mapping[str, Any]) -> str:
    """What a trial's J is, from its task's ``evaluation``: ``Σ E[R]`` (sum, Eq. 1) or
    ``Σ (E[R] + 1·√var[R])`` (ucb with its f_UCB, Eq. 2)."""
    task = (result.get("configuration") or {}).get("task") or {}
    evaluation = task.get("evaluation") or {}
    if evaluation.get("kind") == "ucb":
        return f"Σ (E[R] + {float(evaluation.get('f_ucb', 1.0)):g}·√var[R]) (UCB, Eq. 2)"
    return "Σ E[R] (sum, Eq. 1)"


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
    """The contour levels of one colour scale across ``estimates``' panels: about 20
    round values (``MaxNLocator``) spanning every finite J."""
    finite = np.concatenate([d["value"][np.isfinite(d["value"])] for _, d in estimates])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if high <= low:
        low, high = low - 0.5, high + 0.5
    return MaxNLocator(nbins=20, steps=ROUND_STEPS).tick_values(low, high)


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
    if not same:  # its own lines, below the panel's x label
        axis.annotate(
            _held(data["fixed"], data["units"], 60), xy=(0.5, 0), xycoords=axis.xaxis.label,
            xytext=(0, -4), textcoords="offset points", ha="center", va="top",
            fontsize="x-small",
        )  # fmt: skip
    return mesh


def _annotate(figure, panels, experiment, spec, estimates, same: bool) -> None:
    """The legend of the samples, the title, and (when all agree) what is held, below."""
    handles, labels = panels[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower left", fontsize="small")
    if same:
        held = _held(estimates[0][1]["fixed"], estimates[0][1]["units"], 110)
        figure.supxlabel(held, fontsize="small")
    figure.suptitle(
        f"{experiment['name']}: estimated J at {spec['stage']}, models from each trial's episodes",
        fontsize="medium",
    )


def _colour_bar(figure, panels, mesh, stage: str, quantity: str, several: bool) -> None:
    """One labelled colour bar for the panels of one quantity, with round ticks."""
    where = "these panels" if several else "all panels"
    label = f"J at {stage} = {quantity}\ntotal reward (no unit), one scale for {where}"
    bar = figure.colorbar(mesh, ax=panels, label=label)
    low, high = mesh.levels[0], mesh.levels[-1]
    slack = 1e-9 * (high - low)
    ticks = MaxNLocator(nbins=6, steps=ROUND_STEPS).tick_values(low, high)
    bar.set_ticks([t for t in ticks if low - slack <= t <= high + slack])


def _held(fixed: Mapping[str, float], units: Mapping[str, str], width: int) -> str:
    """The held-fixed inputs, ``held at the samples' medians: a = 1 m, ...``, in lines of
    at most ``width`` characters (or one term) broken between terms, never inside one."""
    if not fixed:
        return "nothing else held fixed"
    terms = [f"{k} = {v:.3g}" + (f" {units[k]}" if units.get(k) else "") for k, v in fixed.items()]
    lines = ["held at the samples' medians:"]
    for n, term in enumerate(terms):
        piece = term + ("," if n < len(terms) - 1 else "")
        if len(lines[-1]) + 1 + len(piece) > width:
            lines.append(piece)
        else:
            lines[-1] += " " + piece
    return "\n".join(lines)
