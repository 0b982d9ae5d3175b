"""What a plugin author implements (DESIGN §4). Base classes are optional conveniences.

Shapes: a leading batch axis ``B`` everywhere; vectors in the stages' declared order.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.registry import PluginConfig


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
    (several where action-less stages follow). Raise :class:`EpisodeFailure` for a
    broken episode.
    """

    Config: ClassVar[type[PluginConfig]] = PluginConfig

    def __init__(self, config: PluginConfig, task: Any = None):
        self.config = config
        self.task = task

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def step(self, stage: str, action: np.ndarray) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def close(self) -> None:
        """Release resources (simulators, files)."""


class Planner:
    """Chooses the actions of a stage and every later stage.

    ``plan(problem, stage, belief, database, rng) -> Plan``; ``problem`` is the task's
    :class:`tddp.core.task.Problem` (evaluation in batches), ``belief`` the known states
    ``{stage: (mean, cov)}``.
    """

    Config: ClassVar[type[PluginConfig]] = PluginConfig

    def __init__(self, config: PluginConfig, task: Any = None):
        self.config = config
        self.task = task

    def plan(self, problem, stage, belief, database, rng):
        raise NotImplementedError

    def state(self) -> dict[str, np.ndarray]:
        """What the planner carries from one plan to the next (e.g. reference states), as
        arrays; the learning loop stores it with every episode so that resumed runs match."""
        return {}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Take back a :meth:`state`."""


def as_batch(array: Any, dim: int, what: str) -> np.ndarray:
    """``(dim,)`` or ``(B, dim)`` -> ``(B, dim)`` float array, with a clear error otherwise."""
    out = np.asarray(array, dtype=float)
    if out.ndim == 1:
        out = out[None, :]
    if out.ndim != 2 or out.shape[1] != dim:
        raise TddpError(f"{what}: expected shape (B, {dim}) or ({dim},), got {out.shape}")
    return out
