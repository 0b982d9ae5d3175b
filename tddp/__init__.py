"""tddp: stochastic DDP through temporally decomposed, learned dynamics.

This package is the composition root (docs/architecture.md): it imports the core, then
the standard plugins, which register themselves with the core's registry; the core
itself imports no plugin. Importing tddp loads no plugin entry points; they are loaded
on the first lookup of a plugin name that is not registered yet.
"""

import tddp.plugins  # noqa: F401  (the standard plugins register themselves on import)
from tddp.core.database import Database
from tddp.core.episode import EpisodeResult
from tddp.core.errors import (
    DatabaseError,
    EpisodeFailure,
    GraphError,
    PluginError,
    PluginFault,
    TddpError,
    ValidationError,
)
from tddp.core.evaluation import BatchEvaluation, Criterion
from tddp.core.graph import ACTION_TOLERANCE
from tddp.core.learning import Result, learn
from tddp.core.protocols import (
    Environment,
    Model,
    Planner,
    PluginConfig,
    ProcessContext,
    Reward,
    StageContext,
)
from tddp.core.registry import (
    environment,
    executor,
    make,
    model,
    planner,
    reward,
)
from tddp.core.runner import run_episodes
from tddp.core.schema import Bifurcation, EvaluationSpec, Process, Stage, TaskSpec
from tddp.core.suites import suite
from tddp.core.task import Evaluation, Plan, Problem, Task, load_task
from tddp.plugins.executors.base import Executor, Outcome
from tddp.plugins.models.function import function_model
from tddp.plugins.rewards.function import function_reward
from tddp.reporting import EpisodeCallback

__version__ = "0.1.0"


def command_app(**options):
    """A typer app whose help reads as the `tddp` command's, for a plugin's own command.

    Option values show as INTEGER, FLOAT, PATH, TEXT or [CHOICE|...] (not Python types),
    arguments as NAME or [NAME]; shell completion is off. ``options`` go to
    ``typer.Typer`` (e.g. ``help=``). The pouring plugin's ``tddp-pouring-render`` is one.
    """
    from tddp.cli.common import command_app as make

    return make(**options)


__all__ = [
    "ACTION_TOLERANCE",
    "BatchEvaluation",
    "Bifurcation",
    "Criterion",
    "command_app",
    "Database",
    "DatabaseError",
    "Environment",
    "environment",
    "EpisodeCallback",
    "EpisodeFailure",
    "EpisodeResult",
    "PluginFault",
    "Evaluation",
    "EvaluationSpec",
    "executor",
    "Executor",
    "function_model",
    "function_reward",
    "GraphError",
    "learn",
    "load_task",
    "make",
    "Model",
    "model",
    "Outcome",
    "Plan",
    "Planner",
    "planner",
    "PluginConfig",
    "PluginError",
    "Problem",
    "Process",
    "ProcessContext",
    "Result",
    "reward",
    "Reward",
    "run_episodes",
    "Stage",
    "StageContext",
    "suite",
    "Task",
    "TaskSpec",
    "TddpError",
    "ValidationError",
]
