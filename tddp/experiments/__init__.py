"""Experiments: conditions × trials of a task, run on an executor, resumable (docs/experiments.md).

``load_experiment(path)`` checks an experiment file and resolves its conditions;
``run_experiment(experiment, directory)`` runs the trials not complete yet;
``plot_results(directory)`` draws the figures of a results folder.

For analyses that re-run or re-read trials (the scripts of ``paper/``): ``warm_start``
loads a model database into a task's models, as an off-line trial does before its test
episodes (which `tddp.run_episodes` then runs with ``models=`` and ``update=False``);
``mean_se``, ``wilson`` and ``paired_difference`` are the statistics of
``comparison.csv`` and ``tddp compare``.
"""

from __future__ import annotations

from tddp.core.database import Database
from tddp.core.learning import warm_start as _warm_start
from tddp.core.task import Task
from tddp.experiments.conditions import Experiment, load_experiment
from tddp.experiments.run import Report, run_experiment
from tddp.experiments.statistics import PairedDifference, mean_se, paired_difference, wilson


def plot_results(*args, **kwargs):
    """Draw every figure of a results folder; see `tddp.experiments.plots.plot_results`."""
    from tddp.experiments.plots import plot_results as plot

    return plot(*args, **kwargs)


def warm_start(task: Task, models: Database) -> int:
    """Add every process and bifurcation sample of ``models`` to ``task``'s learned models.

    What an off-line trial does with its model set's random-action database before it
    plans (and what a resumed `tddp.learn` does with its own database). Processes whose
    model does not learn are left alone.

    Returns:
        The number of samples added.

    Raises:
        tddp.TddpError: a process's samples in ``models`` have other dimensions than the
            task expects (a database of another task).
    """
    return _warm_start(task, models)


__all__ = [
    "Experiment",
    "PairedDifference",
    "Report",
    "load_experiment",
    "mean_se",
    "paired_difference",
    "plot_results",
    "run_experiment",
    "warm_start",
    "wilson",
]
