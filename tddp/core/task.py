"""The task: a validated definition, its graph, and evaluation/planning in dict form.

``Plan`` and ``Problem`` are defined in `tddp.core.problem` and importable from here;
`Task.plan` runs `tddp.core.planning`, which plans each choice of skills
(`tddp.core.graph.Graph.selection_choices`, at most `MAX_SELECTIONS`) and keeps the best.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pydantic

from tddp.core import registry
from tddp.core.branching import MAX_SELECTIONS
from tddp.core.errors import PluginError, TddpError, ValidationError
from tddp.core.evaluation import (
    Criterion,
    ExpectedReward,
)
from tddp.core.graph import Graph, build_graph
from tddp.core.loader import LineMap, pydantic_problems, read_yaml, require_mapping
from tddp.core.planning import plan_selections
from tddp.core.problem import Belief, Plan, Problem
from tddp.core.protocols import Planner
from tddp.core.schema import TaskSpec

if TYPE_CHECKING:
    from tddp.core.database import Database

__all__ = [
    "MAX_SELECTIONS",
    "Evaluation",
    "Plan",
    "Problem",
    "Task",
    "load_task",
    "located_task",
]


@dataclass
class Evaluation:
    """The result of [`Task.evaluate`][tddp.Task.evaluate] for one action sequence.

    ``gradient`` has the nesting of the actions (``{stage: {action name: ∂J/∂a}}``);
    ``beliefs`` maps every predicted stage to ``(mean (D,), cov (D, D))``; ``expected``
    and ``variance`` map rewarded stages to E[R] and var[R].
    """

    value: float
    gradient: dict[str, dict[str, float]]
    beliefs: dict[str, tuple[np.ndarray, np.ndarray]]
    expected: dict[str, float]
    variance: dict[str, float]


class Task:
    """A validated task: its definition (``spec``), graph, criterion, planner and hash."""

    def __init__(self, spec: TaskSpec, *, source: str | None = None):
        self._build(spec, LineMap(source), source)

    def _build(self, spec: TaskSpec, lines: LineMap, source: str | None) -> None:
        self.spec = spec
        self.source = source
        self.lines = lines  # where each field of the definition was written, for messages
        self.graph: Graph = build_graph(spec, self.lines)
        self.criterion = ExpectedReward(spec.evaluation.kind, spec.evaluation.f_ucb)
        problems: list[str] = []
        self._check_block("planner", spec.planner, ("planner",), problems)
        if spec.environment is not None:
            self._check_block("environment", spec.environment, ("environment",), problems)
        if problems:
            raise ValidationError(problems, source)
        self._planner = None

    def _check_block(self, kind, block, loc, problems) -> None:
        try:
            registry.config_of(kind, block)
        except PluginError as error:
            problems.append(self.lines.message(loc + ("plugin",), str(error)))
        except pydantic.ValidationError as error:
            config = registry.lookup(kind, block["plugin"]).factory.Config
            problems.extend(pydantic_problems(error, self.lines, loc, model=config))

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical definition (what a database was written for).

        ``best_reward`` and ``reward_reference`` are left out: they describe the reward
        for people and change nothing an episode records.
        """
        canonical = json.dumps(
            self.spec.model_dump(by_alias=True, exclude={"best_reward", "reward_reference"}),
            sort_keys=True,
            default=_canonical,
        )
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]

    @property
    def stages(self) -> list[str]:
        return list(self.graph.stages)

    # -- vectors <-> dicts -------------------------------------------------------------
    def state_vector(self, stage: str, state: Mapping[str, float] | np.ndarray) -> np.ndarray:
        info = self.graph.check_stage(stage)
        if isinstance(state, Mapping):
            missing = [d for d in info.context.state_names if d not in state]
            extra = [k for k in state if k not in info.context.state_names]
            if missing or extra:
                raise TddpError(
                    f"state of stage {stage!r}: expected dimensions "
                    f"{list(info.context.state_names)}"
                    + (f"; missing {missing}" if missing else "")
                    + (f"; unknown {extra}" if extra else "")
                )
            return np.array([float(state[d]) for d in info.context.state_names])
        vector = np.asarray(state, float).reshape(-1)
        if vector.shape != (info.dim,):
            raise TddpError(
                f"state of stage {stage!r}: expected {info.dim} values, got {vector.shape}"
            )
        return vector

    def outside_bounds(self, stage: str, state: Mapping[str, float] | np.ndarray) -> list[str]:
        """The dimensions of ``state`` outside the stage's declared bounds, as readable text.

        Planning there is legitimate (the models extrapolate), but the learned region and
        the reference search lie within the bounds, so callers warn about it.
        """
        info = self.graph.check_stage(stage)
        vector = self.state_vector(stage, state)
        out = []
        for name, value, (low, high) in zip(
            info.context.state_names, vector, info.context.state_bounds, strict=True
        ):
            # NaN bounds mean an unbounded dimension.
            if value < low or value > high:
                out.append(f"{name}={value:g} outside [{low:g}, {high:g}]")
        return out

    def action_vector(self, stage: str, action: Mapping[str, float] | np.ndarray) -> np.ndarray:
        """``action`` of ``stage`` (``{action name: value}`` or a vector) as a vector (A,),
        its size checked (`check_action` checks the bounds too)."""
        return self.graph.check_stage(stage).action_vector(action)

    def check_action(self, stage: str, action: Any) -> np.ndarray:
        """``action`` of ``stage`` as a vector (A,) within the stage's bounds: the one
        action check, which environments run on every ``step``.

        A value past a bound by at most [`tddp.ACTION_TOLERANCE`][tddp.ACTION_TOLERANCE]
        of the bound's range (rounding) is taken as the bound; a value further out, a NaN
        or a vector of the wrong size raises a [`TddpError`][tddp.TddpError] naming the
        stage and the action.
        """
        return self.graph.check_stage(stage).check_action(action)

    def belief(
        self,
        stage: str,
        state: Mapping[str, float] | np.ndarray,
        observed: Mapping[str, Any] | None = None,
    ) -> dict:
        """Known states as beliefs with zero covariance (the planned-from state is exact).

        Args:
            stage: the stage planned from.
            state: its state, ``{dimension: value}`` or a vector (D,).
            observed: other stages already observed, ``{stage: state}``.

        Returns:
            ``{stage: (mean (D,), cov (D, D) of zeros)}`` for ``stage`` and ``observed``.
        """
        out = {}
        for name, value in {**(observed or {}), stage: state}.items():
            vector = self.state_vector(name, value)
            out[name] = (vector, np.zeros((vector.size, vector.size)))
        return out

    # -- the public surface ------------------------------------------------------------
    def problem(
        self, stage: str, belief: Belief, selections: Mapping[str, str] | None = None
    ) -> Problem:
        self.graph.check_stage(stage)
        return Problem(self.graph, self.criterion, stage, belief, selections)

    def selection_choices(self, stage: str) -> list[dict[str, str]]:
        """Every distinct assignment of skills to the selecting stages from ``stage`` on.

        A selecting stage inside a skill that was not chosen does not matter and is left
        out, so nested selections count once per reachable combination. Raises
        [`TddpError`][tddp.TddpError] beyond `MAX_SELECTIONS` assignments.
        """
        return self.graph.selection_choices(stage)

    def evaluate(
        self,
        stage: str,
        state: Mapping[str, float] | np.ndarray,
        actions: Mapping[str, Mapping[str, float]],
        observed: Mapping[str, Any] | None = None,
        criterion: Criterion | None = None,
        selections: Mapping[str, str] | None = None,
    ) -> Evaluation:
        """J from ``stage`` for one action sequence, with ∂J/∂a, beliefs, E[R], var[R].

        Args:
            stage: the stage evaluated from; its state is known exactly (Σ = 0).
            state: that stage's state, ``{dimension: value}`` or a vector (D,).
            actions: ``{stage: {action name: value}}`` for ``stage`` and every later
                action stage, no more and no fewer.
            observed: other stages already observed, ``{stage: state}``.
            criterion: the criterion J is computed under (default the task's own).
            selections: ``{selecting stage: skill}`` for every selecting stage from
                ``stage`` on; ``actions`` then covers the chosen skills' stages only.

        Returns:
            The [`Evaluation`][tddp.Evaluation]: ``value`` (J), ``gradient`` (∂J/∂a with
            the nesting of ``actions``), the predicted ``beliefs`` and, per rewarded
            stage, ``expected`` (E[R]) and ``variance`` (var[R]).
        """
        problem = self.problem(stage, self.belief(stage, state, observed), selections)
        unknown = [s for s in actions if s not in problem.slices]
        if unknown:
            raise TddpError(
                f"actions given for {unknown}, but planning from {stage!r} chooses "
                f"the actions of {problem.plan_stages} only"
            )
        missing = [s for s in problem.plan_stages if s not in actions]
        if missing:
            raise TddpError(f"evaluating from {stage!r} needs actions for {missing}")
        flat = problem.join({s: self.action_vector(s, a) for s, a in actions.items()})
        result = problem.evaluate(flat, criterion)
        rollout = result.rollout
        gradient = {
            s: dict(zip(self.graph.stages[s].action_names, map(float, g[0]), strict=True))
            for s, g in result.gradient.items()
        }
        return Evaluation(
            value=float(result.value[0]),
            gradient=gradient,
            beliefs={s: (rollout.means[s][0], rollout.covs[s][0]) for s in rollout.stages},
            expected={s: float(v[0]) for s, v in result.expected.items()},
            variance={s: float(v[0]) for s, v in result.variance.items()},
        )

    def planner(self, block: Mapping[str, Any] | None = None):
        """The task's own planner, or a new one built from ``block``.

        The task's own planner is built once and kept: it carries state from one plan to
        the next (the gd planner's reference points), which `plan` and
        [`learn`][tddp.learn] rely on. A ``block`` always builds a new planner. Compare
        [`environment`][tddp.environment], which builds a new environment on every call.
        """
        if block is not None:
            return registry.make("planner", block, self)
        if self._planner is None:
            self._planner = registry.make("planner", self.spec.planner, self)
        return self._planner

    def plan(
        self,
        stage: str,
        state: Mapping[str, float] | np.ndarray,
        database: Database | None = None,
        observed: Mapping[str, Any] | None = None,
        seed: int | None = None,
        rng: np.random.Generator | None = None,
        planner: Planner | None = None,
    ) -> Plan:
        """Choose the actions of ``stage`` and every later stage from a known ``state``.

        The cases with nothing to search are answered here, for every planner: with no
        action left to choose the plan is empty (its value the predicted J); while a
        model the plan depends on cannot predict yet, the actions are uniform random
        within the bounds (``plan.random``, value NaN), unless the planner queries no
        model (a ``model_free = True`` class attribute). Otherwise the planner's
        ``plan(problem, database, rng)`` chooses.

        Args:
            stage: the stage planned from; its state is known exactly (Σ = 0).
            state: that stage's state, ``{dimension: value}`` or a vector (D,).
            database: past episodes for initial guesses and references, or ``None``.
            observed: other stages already observed this episode, ``{stage: state}``.
            seed: seeds a new random generator when ``rng`` is not given.
            rng: the random generator the planner draws from.
            planner: a planner plugin to use instead of the task's own.

        Returns:
            The [`Plan`][tddp.Plan]: actions for ``stage`` and every later action stage,
            the predicted J, and the seconds the plan took.
        """
        rng = rng if rng is not None else np.random.default_rng(seed)
        belief = self.belief(stage, state, observed)
        planner = planner or self.planner()
        name = getattr(type(planner), "plugin_name", "")
        began = time.perf_counter()
        plan = plan_selections(self.graph, self.criterion, stage, belief, planner, database, rng)
        plan.seconds = time.perf_counter() - began
        plan.planner = plan.planner or name
        return plan

    def environment(self, block: Mapping[str, Any] | None = None):
        """A new environment: the task's own, or the one ``block`` names.

        Built anew on every call, unlike [`planner`][tddp.planner]: an environment holds resources
        (a simulator) that whoever asked for it releases with ``close()`` — the episode
        runner does so at the end of its episodes.
        """
        block = block or self.spec.environment
        if block is None:
            raise TddpError(f"task {self.name!r} has no environment block")
        return registry.make("environment", block, self)


def _canonical(value: Any) -> Any:
    """JSON for what a Python-built task may hold: callables by name, arrays as lists."""
    if callable(value):
        return f"{getattr(value, '__module__', '?')}.{getattr(value, '__qualname__', value)}"
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple | set):
        return list(value)
    return repr(value)


def located_task(spec: TaskSpec, lines: LineMap, source: str | None = None) -> Task:
    """The [`Task`][tddp.Task] of ``spec`` read from a file, its problems located by
    ``lines`` (file, line and field); what `load_task` and experiment files build."""
    task = Task.__new__(Task)
    task._build(spec, lines, source)
    return task


def load_task(source: str | Path | Mapping[str, Any] | TaskSpec) -> Task:
    """A validated [`Task`][tddp.Task] from a YAML path, a dict or a [`TaskSpec`][tddp.TaskSpec].

    Raises [`ValidationError`][tddp.ValidationError] whose ``problems`` name file, line and field.
    """
    if isinstance(source, TaskSpec):
        return Task(source)
    if isinstance(source, Mapping):
        data, lines, name = source, LineMap("<task>"), None
    else:
        data, lines = read_yaml(source)
        name = str(source)
    data = require_mapping(data, lines)
    try:
        spec = TaskSpec.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValidationError(pydantic_problems(error, lines, model=TaskSpec), name) from None
    return located_task(spec, lines, name)
