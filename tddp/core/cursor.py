"""Where an episode is: the one place that steps a task's stages through an environment.

An `EpisodeCursor` holds what an episode has observed, the actions it took and the
skills it selected. It says which stage decides next (`EpisodeCursor.next_stage`: the
first stage in the graph's order that is observed and still has an action to take or a
skill to select), calls the environment's ``reset``, ``step`` and ``select`` in the
environment's name (a `tddp.PluginFault` on whatever they raise), checks what they
observed (known stages, vectors of the declared size, finite) and computes the task's
rewards of observed states, which must be finite. The learning loop
(`tddp.core.episode`), the Gymnasium adapter (`tddp.gymnasium_env`) and the
environment checker (`tddp.testing.check_environment`) all step episodes through it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from tddp.core.errors import EpisodeFailure, PluginFault, TddpError
from tddp.core.faults import blamed

if TYPE_CHECKING:
    from tddp.core.graph import Graph


class EpisodeCursor:
    """One episode of ``graph`` in ``env``: observed states, actions, selected skills.

    ``states`` maps each observed stage to its state (D,); ``actions`` each stage acted
    on to its action (A,); ``selected`` each selecting stage to its skill. An action or
    a skill is recorded before the environment is called, so a failing call still says
    what was tried.
    """

    def __init__(self, graph: Graph, env: Any):
        self.graph = graph
        self.env = env
        self.selecting = frozenset(s for s, info in graph.branchings.items() if info.selection)
        self.states: dict[str, np.ndarray] = {}
        self.actions: dict[str, np.ndarray] = {}
        self.selected: dict[str, str] = {}

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        """Begin an episode: the environment's ``reset(seed)``, checked."""
        self.states, self.actions, self.selected = {}, {}, {}
        with blamed("environment", self.env, "reset"):
            observed = self.env.reset(seed)
        return self.observe(observed, "reset")

    def next_stage(self) -> str | None:
        """The next stage to decide at: observed, with an action not taken yet or a skill
        not selected yet (``None`` once there is none)."""
        for name in self.graph.order:
            if name in self.states and (
                (self.graph.stages[name].action_dim and name not in self.actions)
                or (name in self.selecting and name not in self.selected)
            ):
                return name
        return None

    def act(self, stage: str, action: np.ndarray) -> dict[str, np.ndarray]:
        """The environment's ``step(stage, action)``: the stages it newly observed, checked."""
        self.actions[stage] = action
        where = f"step({stage})"
        with blamed("environment", self.env, where):
            observed = self.env.step(stage, action)
        return self.observe(observed, where)

    def select(self, stage: str, skill: str) -> dict[str, np.ndarray]:
        """The environment's ``select(stage, skill)``: the stages it newly observed, checked.

        An environment without skills (``select`` raises ``NotImplementedError``) cannot
        run a task with selections: that is a [`TddpError`][tddp.TddpError], not a failed
        episode.
        """
        self.selected[stage] = skill
        where = f"select({stage})"
        try:
            with blamed("environment", self.env, where):
                observed = self.env.select(stage, skill)
        except PluginFault as fault:
            if isinstance(fault.__cause__, NotImplementedError):
                raise TddpError(str(fault.__cause__)) from None
            raise
        return self.observe(observed, where)

    def observe(self, observed: Any, where: str) -> dict[str, np.ndarray]:
        """``observed`` ({stage: state}) checked and added to ``states``; an
        [`EpisodeFailure`][tddp.EpisodeFailure] names a malformed one."""
        checked = check_observed(self.graph, observed, where)
        self.states.update(checked)
        return checked

    def unobserved(self) -> list[str]:
        """The stages the episode should have observed by now but did not (those of skills
        not chosen and of branches that did not happen are not due)."""
        skipped = self.graph.not_taken(self.states, self.selected)
        return [s for s in self.graph.order if s not in self.states and s not in skipped]

    def finish(self) -> None:
        """Raise an [`EpisodeFailure`][tddp.EpisodeFailure] unless every due stage is observed."""
        missing = self.unobserved()
        if missing:
            raise EpisodeFailure(f"the episode ended without observing {missing}")

    def rewards(self, states: Mapping[str, np.ndarray] | None = None) -> dict[str, float]:
        """R_n(x_n) of the rewarded stages among ``states`` (default: all observed)."""
        return stage_rewards(self.graph, self.states if states is None else states)


def stage_rewards(graph: Graph, states: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The reward of each rewarded stage of ``states``, computed in the reward's name; a
    value that is not one finite number is the reward's fault."""
    out = {}
    for name, state in states.items():
        reward = graph.stages[name].reward
        if reward is not None:
            with blamed("reward", reward, f"stage {name!r}"):
                value = np.asarray(reward.value(state[None]), float).reshape(-1)
                if value.shape != (1,) or not math.isfinite(value[0]):
                    # SQLite would store a NaN total as NULL: a done episode without reward.
                    raise ValueError(f"value() of one state returned {value.tolist()}")
            out[name] = float(value[0])
    return out


def check_observed(graph: Graph, observed: Any, where: str) -> dict[str, np.ndarray]:
    """What an environment's ``where`` returned as {stage: finite vector (D,)}, or an
    [`EpisodeFailure`][tddp.EpisodeFailure] saying what is wrong with it."""
    if not isinstance(observed, Mapping):
        raise EpisodeFailure(
            f"environment {where} returned {type(observed).__name__}, "
            "not a mapping {stage: state}"
        )
    out = {}
    for name, state in observed.items():
        if not isinstance(name, str) or name not in graph.stages:
            raise EpisodeFailure(f"environment {where} returned an unknown stage {name!r}")
        info = graph.stages[name]
        try:
            vector = np.asarray(state, float).reshape(-1)
        except (TypeError, ValueError):
            raise EpisodeFailure(
                f"environment {where} returned a state of stage {name!r} that is not a "
                f"vector of numbers: {str(state)[:200]}"
            ) from None
        if vector.shape != (info.dim,):
            raise EpisodeFailure(
                f"{where} returned {vector.size} values for stage {name!r}, "
                f"which has {info.dim} ({', '.join(info.context.state_names)})"
            )
        if not np.all(np.isfinite(vector)):
            raise EpisodeFailure(
                f"{where} observed a non-finite state of stage {name!r}: {vector.tolist()}"
            )
        out[name] = vector
    return out
