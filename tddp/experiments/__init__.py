"""Experiments: conditions × trials of a task, run on an executor, resumable (docs/experiments.md).

``load_experiment(path)`` checks an experiment file and resolves its conditions;
``run_experiment(experiment, directory)`` runs the trials not complete yet;
``plot_results(directory)`` draws the figures of a results folder.
"""

from tddp.experiments.conditions import Experiment, load_experiment
from tddp.experiments.run import Report, run_experiment


def plot_results(*args, **kwargs):
    """Draw every figure of a results folder; see `tddp.experiments.plots.plot_results`."""
    from tddp.experiments.plots import plot_results as plot

    return plot(*args, **kwargs)


__all__ = ["Experiment", "Report", "load_experiment", "plot_results", "run_experiment"]
