"""The ``pouring`` tddp environment: St5 / St4 / St3 decompositions of the pouring task.

``reset(seed) -> {"x0"}``; ``step("x0", [h_g]) -> {"x1"}``; ``step("x1", [pour_x, pour_z])``
(world coordinates) runs the whole pour and returns the remaining stages (St5: x2, x3, x4;
St4: x2, x3; St3: x2). Names: ``tddp_pouring.stages``; action bounds: the task's own
(those of the decomposition's bundled task for an environment built without one).

The ``skills`` decomposition (a skill graph, ``select: [tip, shake]`` at x2): ``step("x1")``
only moves to the pouring point and returns ``{"x2"}``; ``select("x2", skill)`` returns
``{skill: x2}``; ``step(skill, parameters)`` runs that skill and returns its x3 and x4
(``tip_x3, tip_x4`` or ``shake_x3, shake_x4``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import tddp
from pydantic import Field, model_validator

from tddp_pouring import stages
from tddp_pouring.state_machine import PouringEpisode, PouringFailure
from tddp_pouring.suite import task_file

ALL_ACTION_NAMES = stages.ACTION_NAMES | stages.SKILL_ACTION_NAMES
#: The bundled task whose action bounds an environment built without a task checks.
BUNDLED = {"st5": "st5", "st4": "st4", "st3": "st3", "skills": "st5-skills"}


def check_action(task: tddp.Task, stage: str, action) -> np.ndarray:
    """``action`` as a vector within the bounds ``task`` declares for ``stage``, or a clear
    TddpError (`tddp.Task.check_action`: a value past a bound by no more than rounding,
    `tddp.ACTION_TOLERANCE` of its range, is taken as the bound)."""
    try:
        return task.check_action(stage, action)
    except tddp.TddpError as error:
        raise tddp.TddpError(f"pouring: {error}") from None


@tddp.environment("pouring")
class PouringEnvironment(tddp.Environment):
    """The MuJoCo pouring scene of Sec. IV driven by the grasp-and-pour state machine."""

    class Config(tddp.PluginConfig):
        decomposition: Literal["st5", "st4", "st3", "skills"] = Field(
            "st5",
            description="Stage decomposition of Sec. IV-C, or the skill graph 'skills' "
            "(tip or shake after x2).",
        )
        material: Literal["bouncy", "less_bouncy", "rough"] = Field(
            "bouncy",
            description="Balls: restitution bouncy 0.70 (the paper's), less_bouncy 0.30 "
            "(both frictionless), or rough: 0.30 with sliding friction 0.11.",
        )
        receiver: Literal["default", "wide", "narrow"] = Field(
            "default", description="Receiver inside size: 0.3x0.4, 0.4x0.5 or 0.2x0.3 m (x, y)."
        )
        source: Literal["default", "narrow_mouth"] = Field(
            "default",
            description="Source mouth: the ODE scene's 0.03 m lips (a 0.24 m opening) or "
            "0.06 m lips, a funnel neck with a 0.18 m opening (narrow_mouth).",
        )
        scene: Literal["v1", "v2"] = Field(
            "v1",
            description="Scene version: v1, the scene of every result before the change "
            "(tasks/pouring/README.md, 'Scene versions'), or v2, about twice as fast with "
            "outcomes equivalent in distribution (the bundled task files' choice).",
        )
        receiver_x_range: tuple[float, float] = Field(
            stages.RECEIVER_X_RANGE, description="Receiver base x, uniform per episode (m)."
        )
        receiver_y_range: tuple[float, float] = Field(
            stages.RECEIVER_Y_RANGE, description="Receiver base y, uniform per episode (m)."
        )

        @model_validator(mode="after")
        def _ranges(self):
            for name in ("receiver_x_range", "receiver_y_range"):
                low, high = getattr(self, name)
                if not low <= high:
                    raise ValueError(f"{name}: the low end {low} is above the high end {high}")
            if not 0.45 <= self.receiver_x_range[0]:
                raise ValueError(
                    "receiver_x_range: below 0.45 m the receiver overlaps the "
                    "source's start position"
                )
            return self

    stage_dims = stages.STAGE_DIMS
    action_names = ALL_ACTION_NAMES

    def __init__(self, config: Config, task=None):
        super().__init__(config, task)
        if task is not None:
            self._check_stages(task)
        else:  # the action bounds are those of the decomposition's bundled task
            task = tddp.load_task(task_file(BUNDLED[config.decomposition]))
        self._declared = task
        self.episode = PouringEpisode(
            material=config.material,
            receiver=config.receiver,
            source=config.source,
            version=config.scene,
            receiver_x_range=config.receiver_x_range,
            receiver_y_range=config.receiver_y_range,
            record=False,
        )
        self._next = None

    def _check_stages(self, task) -> None:
        """The task's stages, state and action names must be this decomposition's."""
        wanted = stages.STAGE_DIMS[self.config.decomposition]
        graph = task.graph
        if self.config.decomposition == "skills":
            branching = graph.branchings.get("x2")
            skills = set(stages.SKILL_ACTION_NAMES)
            offered = set(branching.branches) if branching is not None else set()
            if branching is None or not branching.selection or not offered <= skills:
                raise ValueError(
                    "pouring skills: stage 'x2' must select skills among "
                    f"{', '.join(stages.SKILL_ACTION_NAMES)} (select: [tip, shake])"
                )
            # a task may offer one skill only (a baseline): the other's stages are absent
            absent = skills - offered
            wanted = {
                name: dims
                for name, dims in wanted.items()
                if not any(name == s or name.startswith(f"{s}_") for s in absent)
            }
        if list(graph.stages) != list(wanted):
            raise ValueError(
                f"pouring {self.config.decomposition}: the task's stages are "
                f"{', '.join(graph.stages)}; this decomposition observes {', '.join(wanted)}"
            )
        for name, dims in wanted.items():
            info = graph.stages[name]
            if info.context.state_names != dims:
                raise ValueError(
                    f"pouring {self.config.decomposition}: stage {name!r} has state "
                    f"{list(info.context.state_names)}; the environment observes {list(dims)}"
                )
            actions = self._actions().get(name, ())
            if info.action_names != actions:
                raise ValueError(
                    f"pouring: stage {name!r} has action {list(info.action_names)}; the "
                    f"environment takes {list(actions)}"
                )

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        try:
            observed = self.episode.reset(int(seed))
        except PouringFailure as error:
            raise tddp.EpisodeFailure(f"pouring: {error}") from error
        self._next = "x0"
        return stages.decompose(observed, self.config.decomposition)

    def _actions(self) -> dict[str, tuple[str, ...]]:
        """The stages that take an action in this decomposition, with their names."""
        if self.config.decomposition == "skills":
            return ALL_ACTION_NAMES
        return stages.ACTION_NAMES

    def step(self, stage: str, action: np.ndarray) -> dict[str, np.ndarray]:
        if stage not in self._actions():
            raise tddp.TddpError(
                f"pouring: stage {stage!r} takes no action; the actions are "
                f"at stages {', '.join(self._actions())}"
            )
        if stage != self._next:
            expected = "reset(seed) first" if self._next is None else f"stage {self._next!r}"
            raise tddp.TddpError(f"pouring: step({stage!r}) out of order; expected {expected}")
        vector = check_action(self._declared, stage, action)
        skills = self.config.decomposition == "skills"
        try:
            if stage == "x0":
                observed = self.episode.grasp(vector[0])
                self._next = "x1"
            elif stage == "x1" and skills:
                observed = self.episode.move(vector[0], vector[1])
                self._next = "select x2"
            elif stage == "x1":
                observed = self.episode.pour(vector[0], vector[1])
                self._next = None
            else:  # a skill
                run = self.episode.tip if stage == "tip" else self.episode.shake
                observed = {f"{stage}_{k}": v for k, v in run(*vector).items()}
                self._next = None
        except PouringFailure as error:
            self._next = None
            raise tddp.EpisodeFailure(f"pouring: {error}") from error
        return stages.decompose(observed, self.config.decomposition)

    def select(self, stage: str, skill: str) -> dict[str, np.ndarray]:
        """Carry out the skill chosen at x2 (``tip`` or ``shake``): returns ``{skill: x2}``;
        the skill's parameters follow with ``step(skill, ...)``."""
        if self.config.decomposition != "skills":
            raise tddp.TddpError(
                f"pouring {self.config.decomposition}: no stage selects a skill "
                "(the skill graph is decomposition 'skills')"
            )
        if stage != "x2":
            raise tddp.TddpError(f"pouring: stage {stage!r} selects no skill; x2 does")
        if skill not in stages.SKILL_ACTION_NAMES:
            raise tddp.TddpError(
                f"pouring: stage 'x2' selects one of "
                f"{', '.join(stages.SKILL_ACTION_NAMES)}, got {skill!r}"
            )
        if self._next != "select x2":
            expected = "reset(seed) first" if self._next is None else f"stage {self._next!r}"
            raise tddp.TddpError(f"pouring: select('x2') out of order; expected {expected}")
        self._next = skill
        return {skill: self.episode.result_state("x2")}

    def close(self) -> None:
        self.episode = None
