"""Figures of a results folder (PNG and SVG), in the style of the paper's Fig. 7–10.

* ``bars`` (off-line experiments, Fig. 7): per condition and model set, the mean, min and
  max over all test episodes of (a) the reward and (b) the planning time per episode.
* ``curves`` (on-line, Fig. 8/9): each trial's rewards smoothed by a trailing moving
  average (10 episodes), then the mean over trials and a band of ± one standard error.
* ``surface`` (Fig. 10): J estimated from one stage over two of its dimensions (state or
  action), with the models rebuilt from a trial's database; every other dimension at the
  median of the database's samples.

One module per figure (``bars``, ``curves``, ``surface`` with its data in ``estimate``);
``results`` reads a results folder back. Importing the package selects matplotlib's
non-interactive Agg backend before any figure module loads pyplot.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from tddp.experiments.plots.bars import bars_figure  # noqa: E402
from tddp.experiments.plots.curves import (  # noqa: E402
    curves_figure,
    learning_curves,
    moving_average,
)
from tddp.experiments.plots.estimate import estimate_surface  # noqa: E402
from tddp.experiments.plots.results import load_results, read_json  # noqa: E402
from tddp.experiments.plots.surface import surface_figure  # noqa: E402
from tddp.experiments.schema import folder_name  # noqa: E402

FORMATS = ("png", "svg")


def draw(directory, surface: Mapping[str, Any] | None = None) -> dict[str, plt.Figure]:
    """Every figure of a results folder, by name (``bars``, ``curves``, ``surface``)."""
    experiment, results = load_results(directory)
    window = experiment.get("plots", {}).get("window", 10)
    figures = {}
    if experiment["kind"] == "offline":
        figures["bars"] = bars_figure(experiment, results)
    else:
        figures["curves"] = curves_figure(experiment, results, window)
    figure = surface_figure(directory, experiment, results, surface)
    if figure is not None:
        figures["surface"] = figure
    return figures


def plot_results(
    directory: str | Path, out: str | Path | None = None, surface: Mapping[str, Any] | None = None
) -> list[Path]:
    """Draw every figure into ``out`` (default ``DIR/figures``) as PNG and SVG; the paths."""
    directory = Path(directory)
    out = Path(out) if out is not None else directory / "figures"
    figures = draw(directory, surface)  # before any folder is made: DIR may be no results
    out.mkdir(parents=True, exist_ok=True)
    experiment = (
        read_json(directory / "experiment.json")
        if (directory / "experiment.json").is_file()
        else {"name": directory.name}
    )
    written = []
    for name, figure in figures.items():
        for suffix in FORMATS:
            path = out / f"{folder_name(str(experiment['name']), 'experiment')}-{name}.{suffix}"
            figure.savefig(path, dpi=120)
            written.append(path)
        plt.close(figure)
    return written


__all__ = [
    "FORMATS",
    "bars_figure",
    "curves_figure",
    "draw",
    "estimate_surface",
    "learning_curves",
    "load_results",
    "moving_average",
    "plot_results",
    "read_json",
    "surface_figure",
]
