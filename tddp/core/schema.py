"""The task definition: pydantic models equal to the YAML task-file format (docs/task-files.md).

A task built in Python from these classes and the same task loaded from YAML are the
same object and evaluate identically::

    spec = TaskSpec(
        name="toy",
        stages={"start": Stage(state={"p": (-1, 1)}, action={"u": (-0.5, 0.5)}),
                "end": Stage(state={"r": None}, reward={"plugin": "quadratic",
                                                        "target": {"r": 0.3}})},
        processes=[Process(inputs=["start"], output="end",
                           model={"plugin": "linear", "A": [[1.0]], "B": [[1.0]]})],
    )
"""

from __future__ import annotations

import difflib
import math
from typing import Annotated, Any, Literal

import pydantic
from pydantic import Field

Bound = tuple[float, float] | None
PluginBlock = Annotated[dict[str, Any], Field(description="{plugin: NAME, ...its options}")]

_STRICT = pydantic.ConfigDict(extra="forbid", populate_by_name=True)

# What a task may hold (docs/task-files.md, "Limits"): beyond these, models allocate
# O(D²) arrays, sampling overflows or messages become unreadable before anything useful
# could happen, so the file is refused at validation instead.
MAX_NAME = 200
"""Longest task, stage or dimension name (characters)."""
MAX_DIMENSIONS = 1000
"""Most state dimensions of a stage, action dimensions of a stage, or inputs of a process."""
MAX_STAGES = 1000
"""Most stages (and so processes) of a task."""
MAX_VISITS = 20
"""Most visits of a stage that a loop may state (each adds a copy of the loop's stages)."""
MAX_BOUND = 1e100
"""Largest magnitude of a bound: ranges and their squares stay finite in float64."""


def check_name(name: Any, what: str) -> str:
    """``name`` if it is a usable name, else a ``ValueError`` saying why."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"{what} names must be non-empty strings, got {name!r}")
    if len(name) > MAX_NAME:
        raise ValueError(
            f"{what} name {name[:40]!r}… is {len(name)} characters long; at most {MAX_NAME}"
        )
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise ValueError(f"{what} name {name!r} contains a control character")
    return name


def _check_bounds(values: dict[str, Bound], what: str) -> dict[str, Bound]:
    if len(values) > MAX_DIMENSIONS:
        raise ValueError(
            f"{len(values)} {what}s; at most {MAX_DIMENSIONS} (see 'Limits' in docs/task-files.md)"
        )
    for name, bound in values.items():
        check_name(name, what)
        if bound is None:
            continue
        low, high = bound
        if math.isnan(low) or math.isnan(high):
            raise ValueError(f"{what} {name!r}: bounds must be numbers, got [{low}, {high}]")
        if not (abs(low) <= MAX_BOUND and abs(high) <= MAX_BOUND):
            raise ValueError(
                f"{what} {name!r}: bounds must be finite and within ±{MAX_BOUND:g}, got "
                f"[{low}, {high}]; leave a dimension unbounded with null"
            )
        if not low < high:
            raise ValueError(f"{what} {name!r}: low must be below high, got [{low}, {high}]")
    return values


def _check_block(block: dict[str, Any] | None) -> dict[str, Any] | None:
    if block is None:
        return None
    plugin = block.get("plugin")
    if not isinstance(plugin, str) or not plugin:
        raise ValueError("a plugin block needs a 'plugin' key naming a registered plugin")
    return block


class Bifurcation(pydantic.BaseModel):
    """Alternative successors of a stage, taken with probabilities p_b = F_p(x, a).

    ``model`` is a model plugin whose input is the stage's state and action (the layout of
    a process from that stage) and whose output is one probability per branch, clipped
    to [0, 1]. Σ p_b may exceed 1 (branches run in parallel).
    """

    model_config = _STRICT

    branches: list[str] = Field(
        min_length=1,
        max_length=MAX_STAGES,
        description="Successor stages taken with probabilities, in the model's output order.",
    )
    model: PluginBlock | None = Field(
        default=None, description="Bifurcation model plugin block F_p giving p_b per branch."
    )

    @pydantic.model_validator(mode="after")
    def _needs_model(self) -> Bifurcation:
        if self.model is None:
            raise ValueError(
                "a bifurcation needs a probabilities model: model: {plugin: NAME, ...} "
                f"giving one probability per branch ({', '.join(self.branches)})"
            )
        _check_block(self.model)
        return self


class Stage(pydantic.BaseModel):
    """A node of the graph: named state dimensions, an optional action, an optional reward."""

    model_config = _STRICT

    state: dict[str, Bound] = Field(
        description="State dimensions in order: name -> [low, high], or null for unbounded."
    )
    action: dict[str, tuple[float, float]] | None = Field(
        default=None,
        description="Action dimensions in order: name -> [low, high] (bounds are required).",
    )
    reward: PluginBlock | None = Field(
        default=None, description="Reward plugin block on this stage's state, R_n(x_n)."
    )
    select: list[str] | int | None = Field(
        default=None,
        description="A discrete action: the successor stages (skills) one of which is "
        "chosen, or their count N (the stage's N successors, in the order of the processes "
        "that produce them).",
    )
    bifurcation: Bifurcation | None = Field(
        default=None, description="Alternative successors taken with modelled probabilities."
    )
    description: str = Field(default="", description="Free text for people.")
    units: dict[str, str] = Field(
        default_factory=dict,
        exclude=True,  # describes the numbers for people: not part of the task hash
        description="Units of state and action dimensions, {dimension: unit} (e.g. m, rad), "
        "shown in figures and output; dimensions left out have none. Not part of the task hash.",
    )

    @pydantic.field_validator("units")
    @classmethod
    def _units(cls, value: dict[str, str], info: pydantic.ValidationInfo) -> dict[str, str]:
        # state and action are declared first, so they are validated (or missing) here.
        names = list(info.data.get("state") or {}) + list(info.data.get("action") or {})
        for name, unit in value.items():
            if names and name not in names:
                close = difflib.get_close_matches(name, names, n=1)
                hint = f"did you mean {close[0]!r}?" if close else f"dimensions: {', '.join(names)}"
                raise ValueError(f"{name!r} is no state or action dimension of the stage; {hint}")
            if not unit.strip() or len(unit) > 40:
                raise ValueError(f"the unit of {name!r} must be 1-40 characters, got {unit!r}")
        return value

    @pydantic.field_validator("select", mode="before")
    @classmethod
    def _select_kind(cls, value: Any) -> Any:
        # One message for either form, instead of one per member of the union.
        if value is None or isinstance(value, list | tuple):
            return value
        if isinstance(value, int) and not isinstance(value, bool):
            if value < 2:
                raise ValueError(
                    f"a count of choices must be at least 2, got {value}; for one skill "
                    "list it (select: [STAGE])"
                )
            return value
        raise ValueError(
            "expected a list of successor stages (select: [tip, shake]) or their count "
            f"(select: 2), got {value!r}"
        )

    @pydantic.field_validator("select")
    @classmethod
    def _select(cls, value: list[str] | int | None) -> list[str] | int | None:
        if isinstance(value, int):
            return value
        if value is not None and not value:
            raise ValueError(
                "a selection needs at least one skill: select: [STAGE, ...] naming successor stages"
            )
        if value is not None and len(set(value)) != len(value):
            raise ValueError("a skill is listed twice in the selection")
        return value

    @pydantic.model_validator(mode="after")
    def _one_kind(self) -> Stage:
        if self.select is not None and self.bifurcation is not None:
            raise ValueError(
                "a stage either selects its successor (select) or branches with "
                "probabilities (bifurcation), not both; add a stage between them"
            )
        return self

    @pydantic.field_validator("state")
    @classmethod
    def _state(cls, value: dict[str, Bound]) -> dict[str, Bound]:
        if not value:
            raise ValueError("a stage needs at least one state dimension")
        return _check_bounds(value, "state dimension")

    @pydantic.field_validator("action")
    @classmethod
    def _action(cls, value: dict[str, tuple[float, float]] | None):
        if value is None:
            return None
        if not value:
            raise ValueError("an action needs at least one dimension (omit it for none)")
        return _check_bounds(value, "action dimension")

    @pydantic.field_validator("reward")
    @classmethod
    def _reward(cls, value):
        return _check_block(value)


class Process(pydantic.BaseModel):
    """An edge group: maps the states and actions of ``from`` stages to the ``to`` stage."""

    model_config = _STRICT

    inputs: list[str] = Field(
        alias="from",
        min_length=1,
        max_length=MAX_STAGES,
        description="Input stages, in the order of concatenation.",
    )
    output: str = Field(alias="to", description="The stage this process produces.")
    model: PluginBlock = Field(description="Model plugin block, F_n.")
    visits: int | None = Field(
        default=None,
        ge=2,
        le=MAX_VISITS,
        description="Marks a loop back to an earlier stage: how often that stage may be visited.",
    )

    @pydantic.field_validator("model")
    @classmethod
    def _model(cls, value):
        return _check_block(value)


class EvaluationSpec(pydantic.BaseModel):
    """The evaluation J_n: ``sum`` of expected rewards (Eq. 1) or ``ucb`` (Eq. 2)."""

    model_config = _STRICT

    kind: Literal["sum", "ucb"] = Field(default="sum", description="sum (Eq. 1) or ucb (Eq. 2).")
    f_ucb: float = Field(
        default=1.0, allow_inf_nan=False, description="UCB coefficient f_UCB of Eq. 2."
    )


class RewardReference(pydantic.BaseModel):
    """What a task's rewards are judged against besides ``best_reward``; for people.

    ``tddp learn`` prints it under its table; it changes nothing an episode records.
    """

    model_config = _STRICT

    reachable: float | None = Field(
        default=None,
        allow_inf_nan=False,
        description="The total reward a good episode reaches in practice, where that is "
        "below best_reward (pouring: about 0.35).",
    )
    reachable_note: str = Field(
        default="", max_length=200, description="Why that is reachable, printed beside it."
    )
    learned: float | None = Field(
        default=None,
        allow_inf_nan=False,
        description="A recorded learning run's score: the mean reward of its last 10 episodes.",
    )
    learned_failures: float | None = Field(
        default=None,
        ge=0.0,
        le=1.0,
        description="That run's failure rate (reward < 0), from 0 to 1.",
    )
    learned_note: str = Field(
        default="",
        max_length=200,
        description="Where that run is recorded (episodes, trials, revision).",
    )


class TaskSpec(pydantic.BaseModel):
    """A whole task: stages, processes, evaluation, planner and environment."""

    model_config = _STRICT

    name: str = Field(
        min_length=1, max_length=MAX_NAME, description="Task name; recorded with every episode."
    )
    description: str = Field(default="", description="Free text for people.")
    best_reward: float | None = Field(
        default=None,
        allow_inf_nan=False,
        description="The highest total reward an episode can reach, where the task knows "
        "it; printed with every reward summary (pouring: 0.55).",
    )
    reward_reference: RewardReference | None = Field(
        default=None,
        description="What the rewards are judged against besides best_reward: the reward "
        "reachable in practice and a recorded learning run's score. Not part of the hash.",
    )
    stages: dict[str, Stage] = Field(min_length=1, description="Stages by name.")
    processes: list[Process] = Field(default_factory=list, description="Processes (edges).")
    evaluation: EvaluationSpec = Field(
        default_factory=EvaluationSpec, description="Evaluation J_n."
    )
    planner: PluginBlock = Field(
        default_factory=lambda: {"plugin": "gd"}, description="Planner plugin block."
    )
    environment: PluginBlock | None = Field(
        default=None, description="Environment plugin block (needed for learning)."
    )

    @pydantic.field_validator("planner", "environment")
    @classmethod
    def _blocks(cls, value):
        return _check_block(value)

    @pydantic.field_validator("name")
    @classmethod
    def _name(cls, value: str) -> str:
        return check_name(value, "task")

    @pydantic.model_validator(mode="after")
    def _reference_below_best(self) -> TaskSpec:
        reference, best = self.reward_reference, self.best_reward
        if reference is not None and best is not None:
            for what in ("reachable", "learned"):
                value = getattr(reference, what)
                if value is not None and value > best:
                    raise ValueError(f"reward_reference.{what} {value} exceeds best_reward {best}")
        return self

    @pydantic.field_validator("stages")
    @classmethod
    def _stages(cls, value: dict[str, Stage]) -> dict[str, Stage]:
        if len(value) > MAX_STAGES:
            raise ValueError(f"{len(value)} stages; at most {MAX_STAGES}")
        for name in value:
            check_name(name, "stage")
        return value

    @pydantic.field_validator("processes")
    @classmethod
    def _processes(cls, value: list[Process]) -> list[Process]:
        if len(value) > MAX_STAGES:
            raise ValueError(f"{len(value)} processes; at most {MAX_STAGES}")
        return value


def field_docs() -> dict[str, str]:
    """Every field of the schema, dotted (``stages.*.state``), with its description."""
    out: dict[str, str] = {}

    def walk(model: type[pydantic.BaseModel], prefix: str) -> None:
        for name, field in model.model_fields.items():
            key = f"{prefix}{field.alias or name}"
            out[key] = field.description or ""
            sub = {
                "stages": (Stage, ".*."),
                "bifurcation": (Bifurcation, "."),
                "processes": (Process, "[]."),
                "evaluation": (EvaluationSpec, "."),
            }.get(name if model in (TaskSpec, Stage) else "")
            if sub:
                walk(sub[0], key + sub[1])

    walk(TaskSpec, "")
    return out
