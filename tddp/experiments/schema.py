"""The experiment file: a task, conditions that override it, the kind, trials and a seed.

See docs/experiments.md for every field. The models here only check the shape of the
file; :mod:`tddp.experiments.conditions` resolves each condition into a task and checks
that task as a task file would be checked.
"""

from __future__ import annotations

import re
import warnings
from typing import Annotated, Any, Literal

import pydantic
from pydantic import Field, field_validator, model_validator

Block = dict[str, Any]
_FOLDER = re.compile(r"[^A-Za-z0-9._+-]+")

# Bounds on the counts of an experiment (docs/experiments.md, "Limits"): the trial list
# is built before the first trial runs, so a count of 1e9 would fill memory, not run.
MAX_TRIALS = 10_000
"""Most trials per condition."""
MAX_EPISODES = 1_000_000
"""Most episodes of a learning run or a model set."""
MAX_CONDITIONS = 1_000
"""Most conditions (and model sets) of an experiment."""
MAX_NAME = 200
"""Longest experiment, condition or model set name (characters)."""
REFERENCE_PASSES = 10
"""Default cap on the off-line reference training's passes: the pouring St5 task's model
sets of 30 and 90 random episodes settle in 3 (docs/planning.md)."""
REFERENCE_TOLERANCE = 0.01
"""Default movement (fraction of the box) below which the reference training stops."""


def folder_name(name: str, fallback: str = "condition") -> str:
    """A safe file name for ``name``: ``Grad/Full`` -> ``Grad-Full``, ``../..`` -> fallback.

    Only letters, digits and ``._+-`` remain, never a leading or trailing ``-`` or ``.``,
    so the result can neither climb out of a folder nor name an absolute path.
    """
    return _FOLDER.sub("-", name).strip("-.")[:MAX_NAME] or fallback


def _path_text(value: str | None) -> str | None:
    if value is not None and any(ord(c) < 32 for c in value):
        raise ValueError(f"a file name cannot contain control characters (NUL...), got {value!r}")
    return value


class Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)


class Online(Strict):
    """On-line learning from scratch (Fig. 8, 9): every trial learns for ``episodes``."""

    episodes: int = Field(
        ge=1, le=MAX_EPISODES, description="Episodes of each trial's learning run."
    )


class Offline(Strict):
    """Models learned beforehand from random actions, then planned episodes (Fig. 7)."""

    model_sets: dict[str, int] = Field(
        min_length=1,
        max_length=MAX_CONDITIONS,
        description="Model set name -> episodes of random actions it is learned from "
        "(the paper's Model-1: 90, Model-2: 30).",
    )
    test_episodes: int = Field(
        default=1, ge=1, le=MAX_EPISODES, description="Planned episodes per trial and model set."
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
    train_references: bool = Field(
        default=True,
        description="Before the test episodes, train a planner's reference states on the "
        "model set's episodes as the on-line loop would (planners with references: gd).",
    )
    reference_passes: int = Field(
        default=REFERENCE_PASSES,
        ge=1,
        le=1000,
        description="Most passes of the reference training over the model set's episodes "
        "(formerly reference_rounds, which gd's StepGDRef sweeps are called).",
    )
    reference_tolerance: float = Field(
        default=REFERENCE_TOLERANCE,
        ge=0,
        description="The reference training stops after a pass that moves no best "
        "reference point by this fraction of its box.",
    )

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data: Any) -> Any:
        # `reference_rounds` was this field's name until it was renamed so as not to mean
        # two things (gd's `reference_rounds` are StepGDRef sweeps per plan).
        if not isinstance(data, dict) or "reference_rounds" not in data:
            return data
        if "reference_passes" in data:
            raise ValueError(
                "offline: reference_rounds is the old name of reference_passes; give only "
                "reference_passes"
            )
        warnings.warn(
            "offline.reference_rounds is deprecated: it is now called reference_passes "
            "(the old name is read until a later release)",
            FutureWarning,
            stacklevel=2,
        )
        data = dict(data)
        data["reference_passes"] = data.pop("reference_rounds")
        return data

    @field_validator("model_sets")
    @classmethod
    def _positive(cls, value: dict[str, int]) -> dict[str, int]:
        for name, episodes in value.items():
            if len(name) > MAX_NAME:
                raise ValueError(f"model set name {name[:40]!r}…: at most {MAX_NAME} characters")
            if not 1 <= episodes <= MAX_EPISODES:
                raise ValueError(
                    f"model set {name!r}: needs 1 to {MAX_EPISODES} episodes, got {episodes}"
                )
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

    _task = field_validator("task")(_path_text)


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
    trial: int = Field(
        default=0, ge=0, description="The trial whose models are drawn (when trials is not given)."
    )
    trials: list[Annotated[int, Field(ge=0)]] | Literal["all"] | None = Field(
        default=None,
        description="Several trials, one row of panels each: a list of trial numbers or all.",
    )
    grid: int = Field(default=25, ge=3, le=200, description="Points per axis.")

    @model_validator(mode="after")
    def _one_choice(self) -> Surface:
        if self.trials is not None and self.trial != 0:
            raise ValueError("give trial (one) or trials (several), not both")
        if isinstance(self.trials, list) and not self.trials:
            raise ValueError("trials: name at least one trial, or write all")
        return self


class Plots(Strict):
    surface: Surface | None = None
    window: int = Field(default=10, ge=1, description="Moving-average window of the curves.")
    per_trial: bool = Field(
        default=False, description="Also draw every trial's curve, thin, under the means."
    )


class ExperimentSpec(Strict):
    name: str = Field(
        min_length=1,
        max_length=MAX_NAME,
        description="Experiment name; its results folder and figures are named after it "
        "(made a safe file name).",
    )
    description: str = ""
    task: str = Field(description="The task file (relative to the experiment file).")
    kind: Literal["offline", "online"]
    trials: int = Field(ge=1, le=MAX_TRIALS, description="Trials per condition.")
    seed: int = Field(default=0, ge=0, description="Root seed of every trial's seed.")
    online: Online | None = None
    offline: Offline | None = None
    defaults: Condition | None = Field(
        default=None,
        description="Overrides applied to every condition before its own.",
    )
    conditions: dict[str, Condition | None] = Field(min_length=1, max_length=MAX_CONDITIONS)
    executor: Block = Field(
        default_factory=lambda: {"plugin": "local"}, description="Executor plugin block."
    )
    plots: Plots = Field(default_factory=Plots)

    _task = field_validator("task")(_path_text)

    @model_validator(mode="after")
    def _surface_trials(self) -> ExperimentSpec:
        surface = self.plots.surface
        if surface is not None and isinstance(surface.trials, list):
            missing = [n for n in surface.trials if n >= self.trials]
            if missing:
                raise ValueError(
                    f"plots.surface.trials: no trial {missing[0]}; the experiment has trials "
                    f"0..{self.trials - 1}"
                )
        return self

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
            if len(name) > MAX_NAME:
                raise ValueError(f"condition name {name[:40]!r}…: at most {MAX_NAME} characters")
            folder = folder_name(name)
            if folder in seen:
                raise ValueError(
                    f"conditions {seen[folder]!r} and {name!r} would share the results "
                    f"folder {folder!r}; rename one"
                )
            seen[folder] = name
        return value
