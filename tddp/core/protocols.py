"""What a plugin author implements, and what a plugin is told (docs/architecture.md).

The base classes are optional conveniences; ``PluginConfig`` is the base of every
plugin's options; ``StageContext`` and ``ProcessContext`` describe a reward's stage and
a model's process. This module imports nothing of tddp, so that every layer may use it.

Shapes: a leading batch axis ``B`` everywhere; vectors in the stages' declared order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import pydantic


class PluginConfig(pydantic.BaseModel):
    """Base of every plugin's ``Config``: unknown keys are errors and configs are frozen."""

    # No infinities or NaNs in any option: they validate as floats, then crash the sampler
    # or the optimiser, or turn every reward into NaN, mid-run.
    model_config = pydantic.ConfigDict(
        extra="forbid", frozen=True, arbitrary_types_allowed=True, allow_inf_nan=False
    )


@dataclass(frozen=True)
class StageContext:
    """What a reward plugin is told about its stage."""

    name: str
    state_names: tuple[str, ...]
    state_bounds: np.ndarray  # (D, 2), NaN where unbounded

    @property
    def dim(self) -> int:
        return len(self.state_names)


@dataclass(frozen=True)
class ProcessContext:
    """What a model plugin is told about its process.

    The input is ``[x_from[0], x_from[1], ..., a_from[0], a_from[1], ...]`` of dimension
    ``state_dim + action_dim``; the output is the ``to`` stage's state.
    """

    name: str
    inputs: tuple[str, ...]
    output: str
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    input_bounds: np.ndarray  # (D_in, 2), NaN where unbounded
    output_bounds: np.ndarray  # (D_out, 2)
    state_dim: int
    action_dim: int

    @property
    def input_dim(self) -> int:
        return self.state_dim + self.action_dim

    @property
    def output_dim(self) -> int:
        return len(self.output_names)


class Model:
    """A process model F_n.

    ``predict(mean (B, D_in), cov (B, D_in, D_in)) -> (mean (B, D_out),
    cov (B, D_out, D_out), jacobian (B, D_out, D_in))``, where the input is the
    process's input states and actions concatenated (see ``ProcessContext``) and the
    Jacobian is d(output mean)/d(input mean).

    Attributes:
        exact_jacobian: the Jacobian is the exact derivative of the predicted mean
            (``tddp.testing.check_model`` then checks it against central differences).
        learned: the model learns from samples through ``update``.
    """

    Config: ClassVar[type[PluginConfig]] = PluginConfig
    exact_jacobian: ClassVar[bool] = True
    learned: ClassVar[bool] = False

    def __init__(self, config: PluginConfig, context: Any = None):
        self.config = config
        self.context = context

    @property
    def ready(self) -> bool:
        """Whether the model can predict yet (learned models need samples first)."""
        return True

    def predict(self, mean: np.ndarray, cov: np.ndarray):
        raise NotImplementedError

    def update(self, inputs: np.ndarray, outputs: np.ndarray) -> None:
        """Add samples ``inputs (M, D_in)``, ``outputs (M, D_out)``; analytic models ignore it."""


def checked_prediction(result: Any, batch: int, input_dim: int, output_dim: int):
    """A model's ``predict`` return as float arrays, refused unless it is the contract's
    ``(mean (B, D_out), cov (B, D_out, D_out), jacobian (B, D_out, D_in))``.

    Every caller of a model's ``predict`` in tddp passes its return through here, inside
    the blame of that model (``tddp.core.faults.blamed``): a model that returns, say, a
    mean of shape (B,) for one output fails in its own name, with the expected shape,
    instead of in the planner that would use it. Raises ``ValueError``.
    """
    try:
        mean, cov, jacobian = result
    except (TypeError, ValueError):
        raise ValueError(
            f"predict returned {type(result).__name__}; expected (mean, cov, jacobian)"
        ) from None
    out = []
    expected = (
        (batch, output_dim),
        (batch, output_dim, output_dim),
        (batch, output_dim, input_dim),
    )
    names = ("mean", "cov", "jacobian")
    for name, value, shape in zip(names, (mean, cov, jacobian), expected, strict=True):
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"predict returned a {name} of type {type(value).__name__}; expected an "
                f"array of shape {shape}"
            ) from None
        if array.shape != shape:
            layout = {"mean": "(B, D_out)", "cov": "(B, D_out, D_out)"}.get(
                name, "(B, D_out, D_in)"
            )
            raise ValueError(
                f"predict returned a {name} of shape {array.shape}; expected {layout} = {shape}"
            )
        out.append(array)
    return tuple(out)


class Reward:
    """A reward R(x) on one stage's state.

    ``value(x (B, D)) -> (B,)``. Define ``gradient(x) -> (B, D)`` and
    ``hessian(x) -> (B, D, D)`` for exact expectations; without them the core uses a
    numeric Taylor expansion with a step scaled to the belief's spread.
    """

    Config: ClassVar[type[PluginConfig]] = PluginConfig

    def __init__(self, config: PluginConfig, context: Any = None):
        self.config = config
        self.context = context

    def value(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class Environment:
    """The world a task acts in.

    ``reset(seed) -> {stage: state (D,)}`` for the stages observed at the start;
    ``step(stage, action (A,)) -> {stage: state}`` for every newly observed stage
    (several where action-less stages follow). Raise [`EpisodeFailure`][tddp.EpisodeFailure] for a
    broken episode. A task with skills (``select:``) also needs
    ``select(stage, skill) -> {stage: state}``: carry out the skill chosen at ``stage``
    (after its ``step``, when it has an action) and return the newly observed stages.
    """

    Config: ClassVar[type[PluginConfig]] = PluginConfig

    def __init__(self, config: PluginConfig, task: Any = None):
        self.config = config
        self.task = task

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def step(self, stage: str, action: np.ndarray) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def select(self, stage: str, skill: str) -> dict[str, np.ndarray]:
        raise NotImplementedError(
            f"the environment {type(self).__name__} cannot carry out skill selections "
            f"(it has no select(stage, skill)); stage {stage!r} selected {skill!r}"
        )

    def close(self) -> None:
        """Release resources (simulators, files)."""


class Planner:
    """Chooses the actions of a stage and every later stage.

    ``plan(problem, database, rng) -> Plan``; ``problem`` is the task's
    [`tddp.core.task.Problem`][tddp.Problem]: the stage planned from (``problem.stage``), the known
    states (``problem.belief``, ``{stage: (mean, cov)}``), the action bounds and
    evaluation in batches. ``database`` (or ``None``) holds past episodes. ``Task.plan``
    answers the cases with nothing to search itself (no action left: an empty plan; a
    model that cannot predict yet: uniform random actions), so ``plan`` is only asked
    with ``problem.dim > 0`` and ``problem.ready`` — or, for a planner that queries no
    model (``model_free = True``), whether or not the models can predict.
    """

    Config: ClassVar[type[PluginConfig]] = PluginConfig
    #: True for a planner that queries no model: it plans before the models can predict.
    model_free: ClassVar[bool] = False

    def __init__(self, config: PluginConfig, task: Any = None):
        self.config = config
        self.task = task

    def plan(self, problem, database, rng):
        raise NotImplementedError

    def state(self) -> dict[str, np.ndarray]:
        """What the planner carries from one plan to the next (e.g. reference states), as
        arrays; the learning loop stores it with every episode so that resumed runs match."""
        return {}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Take back a `state`."""


# -- optional planner abilities ------------------------------------------------------------
# A planner need not derive from `Planner`. What the learning loop and the experiments ask
# of it beyond `plan` is one of these protocols, checked with `isinstance` (which tests that
# the methods exist, not their signatures): a planner without them still plans, and is
# then simply not asked.


@runtime_checkable
class StatefulPlanner(Protocol):
    """A planner that carries state from one plan to the next (gd's reference points).

    ``state()`` is stored with every episode; a resumed run, or the next off-line test
    episode of a resumed trial, hands it back with ``restore(state)`` so that it matches
    an uninterrupted one. `Planner` implements both (no state).
    """

    def state(self) -> dict[str, np.ndarray]: ...

    def restore(self, state: dict[str, np.ndarray]) -> None: ...


@runtime_checkable
class ReferenceTrainer(Protocol):
    """A planner that trains its references on a database before an off-line trial.

    ``train_references(task, database, rng, passes, tolerance)`` replays the database's
    episodes through the on-line reference update, at most ``passes`` times and until a
    pass moves no reference by ``tolerance`` of its box; it returns a report with
    ``as_dict()``, or ``None`` when the planner has no references to train (then nothing
    is trained). ``training_options()`` names the options the training reads: conditions
    whose planners agree in them (and in the task's models) share one training, restored
    through `StatefulPlanner`; ``None`` shares none.
    """

    def train_references(
        self, task: Any, database: Any, rng: np.random.Generator, passes: int, tolerance: float
    ) -> Any: ...

    def training_options(self) -> dict[str, Any] | None: ...
