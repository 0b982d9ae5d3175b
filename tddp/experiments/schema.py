"""The experiment file: a task, conditions that override it, the kind, trials and a seed.

See docs/experiments.md for every field. The models here only check the shape of the
file; :mod:`tddp.experiments.conditions` resolves each condition into a task and checks
that task as a task file would be checked.
"""

from __future__ import annotations

import re
from typing import Any, Literal

import pydantic
from pydantic import Field, field_validator

Block = dict[str, Any]
_FOLDER = re.compile(r"[^A-Za-z0-9._+-]+")


def folder_name(condition: str) -> str:
    """The folder of a condition's trials: ``Grad/Full`` -> ``Grad-Full``."""
    return _FOLDER.sub("-", condition).strip("-.") or "condition"


class Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)


class Online(Strict):
    """On-line learning from scratch (Fig. 8, 9): every trial learns for ``episodes``."""

    episodes: int = Field(ge=1, description="Episodes of each trial's learning run.")


class Offline(Strict):
    """Models learned beforehand from random actions, then planned episodes (Fig. 7)."""

    model_sets: dict[str, int] = Field(
        min_length=1,
        description="Model set name -> episodes of random actions it is learned from "
        "(the paper's Model-1: 90, Model-2: 30).",
    )
    test_episodes: int = Field(
        default=1, ge=1, description="Planned episodes per trial and model set."
    )
    shared_models: bool = Field(
        default=True,
        description="One database per model set for the whole experiment (false: each "
        "trial learns its own from its own random episodes).",
    )
    random_planner: Block = Field(
        default_factory=lambda: {"plugin": "random", "samples": 1},
        description="Planner block of the random-action episodes.",
    )

    @field_validator("model_sets")
    @classmethod
    def _positive(cls, value: dict[str, int]) -> dict[str, int]:
        for name, episodes in value.items():
            if episodes < 1:
                raise ValueError(f"model set {name!r}: needs at least 1 episode, got {episodes}")
        return value


class Condition(Strict):
    """One condition: overrides deep-merged into the experiment's task (or another task)."""

    task: str | None = Field(
        default=None, description="Another task file (relative to the experiment file)."
    )
    planner: Block | None = Field(default=None, description="Merged into the planner block.")
    evaluation: Block | None = Field(default=None, description="Merged into `evaluation`.")
    environment: Block | None = Field(default=None, description="Merged into `environment`.")
    models: dict[str, Block] | None = Field(
        default=None,
        description="Model plugin name -> options merged into every process model of "
        "that plugin (e.g. {lwr: {expectation: false}}).",
    )
    override: Block | None = Field(
        default=None, description="Any other part of the task, deep-merged."
    )


class Surface(Strict):
    """The Fig. 10 surface: estimated J at ``stage`` over two of its dimensions."""

    stage: str = Field(description="Stage J is estimated at (the paper's x1).")
    x: str = Field(
        description="A state or action dimension of the stage (`state:NAME` or "
        "`action:NAME` where the name is ambiguous)."
    )
    y: str = Field(description="A second dimension, as `x`.")
    conditions: list[str] | None = Field(
        default=None, description="Conditions drawn (default: all)."
    )
    trial: int = Field(default=0, ge=0, description="The trial whose models are drawn.")
    grid: int = Field(default=25, ge=3, le=200, description="Points per axis.")


class Plots(Strict):
    surface: Surface | None = None
    window: int = Field(default=10, ge=1, description="Moving-average window of the curves.")


class ExperimentSpec(Strict):
    name: str = Field(min_length=1)
    description: str = ""
    task: str = Field(description="The task file (relative to the experiment file).")
    kind: Literal["offline", "online"]
    trials: int = Field(ge=1, description="Trials per condition.")
    seed: int = Field(default=0, ge=0, description="Root seed of every trial's seed.")
    online: Online | None = None
    offline: Offline | None = None
    defaults: Condition | None = Field(
        default=None,
        description="Overrides applied to every condition before its own.",
    )
    conditions: dict[str, Condition | None] = Field(min_length=1)
    executor: Block = Field(
        default_factory=lambda: {"plugin": "local"}, description="Executor plugin block."
    )
    plots: Plots = Field(default_factory=Plots)

    @field_validator("executor")
    @classmethod
    def _plugin(cls, value: Block) -> Block:
        if "plugin" not in value:
            raise ValueError("an executor block needs a 'plugin' key (local, dask or ray)")
        return value

    @field_validator("conditions")
    @classmethod
    def _folders(cls, value: dict[str, Condition | None]) -> dict[str, Condition | None]:
        seen: dict[str, str] = {}
        for name in value:
            folder = folder_name(name)
            if folder in seen:
                raise ValueError(
                    f"conditions {seen[folder]!r} and {name!r} would share the results "
                    f"folder {folder!r}; rename one"
                )
            seen[folder] = name
        return value
