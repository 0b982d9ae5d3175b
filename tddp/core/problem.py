"""Planning from one stage: the ``Problem`` a planner works on and the ``Plan`` it returns."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.evaluation import BatchEvaluation, Criterion, evaluate, forward

if TYPE_CHECKING:
    from tddp.core.database import Database
    from tddp.core.graph import Graph

Belief = Mapping[str, tuple[np.ndarray, np.ndarray]]


@dataclass
class Plan:
    """Actions for the planned stage and every later stage, and the predicted J.

    ``actions`` has the nesting ``{stage: {action name: value}}``; ``vector`` is the
    same actions as a flat array in `Problem.slices` order.
    """

    actions: dict[str, dict[str, float]]
    value: float
    seconds: float = 0.0
    iterations: int = 0
    planner: str = ""
    vector: np.ndarray = field(default_factory=lambda: np.zeros(0))
    random: bool = False  # chosen at random because a model could not predict yet
    #: Why the plan is uniform random instead of the planner's ("" when it is not).
    fallback: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    selections: dict[str, str] = field(default_factory=dict)  # selecting stage -> skill


class Problem:
    """Planning from one stage: the action stages as one flat vector, evaluated in batches.

    ``evaluate(flat (B, K))`` returns a `BatchEvaluation` whose ``gradient`` maps
    each action stage to (B, A); `flat_gradient` joins them into (B, K).

    ``selections`` fixes the skill of every selecting stage at or after ``stage``
    ({stage: skill}); the actions of skills not chosen are not part of the problem.
    Made by ``Task.problem`` from the task's graph and criterion.
    """

    def __init__(
        self,
        graph: Graph,
        criterion: Criterion,
        stage: str,
        belief: Belief,
        selections: Mapping[str, str] | None = None,
    ):
        self.graph = graph
        self.stage = stage
        self.belief = dict(belief)
        self.selections = dict(selections or {})
        self.skipped = self.graph.check_selections(stage, self.selections)
        self.plan_stages = self.graph.action_stages(stage, self.selections)
        self.slices: dict[str, slice] = {}
        offset = 0
        for name in self.plan_stages:
            dim = self.graph.stages[name].action_dim
            self.slices[name] = slice(offset, offset + dim)
            offset += dim
        self.dim = offset
        self.bounds = (
            np.concatenate([self.graph.stages[s].action_bounds for s in self.plan_stages])
            if self.plan_stages
            else np.zeros((0, 2))
        )
        self.criterion = criterion

    @property
    def stages(self) -> list[str]:
        """The stages after the planned one that this problem predicts (chosen skills only)."""
        return [s for s in self.graph.descendants(self.stage) if s not in self.skipped]

    @property
    def ready(self) -> bool:
        """Whether every model this plan depends on can predict."""
        return not self.unready()

    def unready(self) -> list[str]:
        """What this plan depends on that cannot predict yet: processes as ``a->b``, and
        branchings (whose learned skill models are not ready) by their stage."""
        below = set(self.graph.descendants(self.stage)) - self.skipped
        waiting = [
            f"{'+'.join(p.inputs)}->{p.output}"
            for p in self.graph.processes
            if p.output in below and not p.model.ready
        ]
        waiting += [
            f"the branching at {name}"
            for name, b in self.graph.branchings.items()
            if not b.selection
            and (name == self.stage or name in below)
            and not getattr(b.model, "ready", True)
        ]
        return waiting

    def split(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """Flat action vectors (B, K) or (K,) as ``{stage: actions (B, A)}`` by `slices`."""
        flat = np.asarray(flat, float)
        flat = flat[None] if flat.ndim == 1 else flat
        if flat.ndim != 2 or flat.shape[1] != self.dim:
            raise TddpError(f"action vectors: expected shape (B, {self.dim}), got {flat.shape}")
        return {name: flat[:, where] for name, where in self.slices.items()}

    def join(self, actions: Mapping[str, np.ndarray]) -> np.ndarray:
        """``{stage: actions (B, A) or (A,)}`` of every planned stage as flat vectors (B, K);
        the inverse of `split`."""
        parts = [
            np.asarray(actions[name], float).reshape(-1, self.graph.stages[name].action_dim)
            for name in self.plan_stages
        ]
        return np.concatenate(parts, axis=1) if parts else np.zeros((1, 0))

    def clip(self, flat: np.ndarray) -> np.ndarray:
        """Flat action vectors (B, K) or (K,) clipped to the bounds (`bounds`, (K, 2))."""
        return np.clip(flat, self.bounds[:, 0], self.bounds[:, 1])

    def random(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """``count`` action vectors uniform within the bounds (count, K)."""
        return rng.uniform(self.bounds[:, 0], self.bounds[:, 1], size=(count, self.dim))

    def evaluate(
        self, flat: np.ndarray, criterion: Criterion | None = None, gradient: bool = True
    ) -> BatchEvaluation:
        """J of each of a batch of action sequences: the forward pass, the expected
        rewards and, with ``gradient``, the backward pass for ∂J/∂a.

        Args:
            flat: action vectors (B, K) in `slices` order, or one (K,).
            criterion: the criterion J is computed under (default the task's own).
            gradient: whether to compute ∂J/∂a.

        Returns:
            A `BatchEvaluation`: ``value`` (B,), ``gradient`` ``{stage: (B, A)}`` (see
            `flat_gradient`), ``expected`` and ``variance`` per rewarded stage (B,), and
            the ``rollout`` (the beliefs of every predicted stage).
        """
        actions = self.split(flat)
        rollout = forward(self.graph, self.stage, self.belief, actions, self.selections)
        result = evaluate(self.graph, rollout, criterion or self.criterion, gradient)
        rows = np.shape(flat)[0] if np.ndim(flat) == 2 else 1
        if not actions and rows != len(result.value):
            # No action left to vary: every candidate has the same J; keep the (B,) shape.
            result = replace(
                result,
                value=np.repeat(result.value, rows),
                expected={s: np.repeat(v, rows) for s, v in result.expected.items()},
                variance={s: np.repeat(v, rows) for s, v in result.variance.items()},
            )
        return result

    def past_actions(
        self, database: Database | None, episodes: int = 10, min_reward: float | None = None
    ) -> np.ndarray:
        """Past action sequences from this stage on, clipped to the bounds.

        Episodes that did not act at every planned stage, or acted with another action
        shape, are left out.

        Args:
            database: the [`Database`][tddp.Database] to read, or ``None``.
            episodes: how many of its best done episodes (by total reward) to read.
            min_reward: only episodes with at least this total reward.

        Returns:
            (M, K) action vectors in `slices` order; (0, K) without a database.
        """
        if database is None or self.dim == 0:
            return np.zeros((0, self.dim))
        rows = []
        for row in database.best_episodes(episodes, min_reward=min_reward):
            taken = database.actions_from(row.id, list(self.plan_stages))
            if any(s not in taken or taken[s] is None for s in self.plan_stages):
                continue
            try:
                rows.append(self.join({s: np.asarray(taken[s], float) for s in taken})[0])
            except ValueError:
                continue  # recorded under a different action shape
        if not rows:
            return np.zeros((0, self.dim))
        return self.clip(np.array(rows))

    def flat_gradient(self, result: BatchEvaluation) -> np.ndarray:
        """∂J/∂a of an `evaluate` result as flat vectors (B, K), in `slices` order."""
        return self.join(result.gradient)

    def to_plan(self, flat: np.ndarray, value: float, **info: Any) -> Plan:
        """The [`Plan`][tddp.Plan] of one flat action vector (K,) with predicted J ``value``.

        ``info`` sets further fields of the plan (``iterations``, ``random``,
        ``fallback``, ``info``, ...); the plan's ``selections`` are the problem's.
        """
        flat = np.asarray(flat, float).reshape(self.dim)
        actions = {
            name: dict(
                zip(self.graph.stages[name].action_names, map(float, flat[where]), strict=True)
            )
            for name, where in self.slices.items()
        }
        return Plan(
            actions=actions,
            value=float(value),
            vector=flat.copy(),
            selections=dict(self.selections),
            **info,
        )
