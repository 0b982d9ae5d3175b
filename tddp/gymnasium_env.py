"""Any task with an environment plugin as a Gymnasium environment (extra ``tddp[gymnasium]``).

One Gymnasium step per decision, in the graph's order: ``step(action)`` carries out the
next stage with an action or a skill selection and returns the stages the environment
newly observed.

* Action space: ``Dict`` over those stages (``TaskEnv.action_stages``): a stage with an
  action has ``Box(low, high, (A,))``; a selecting stage (``select:``) has
  ``Discrete(K)``, the index of the skill in its ``select`` list; a stage with both has
  ``Dict({"action": Box, "skill": Discrete(K)})``. A step reads only the entry of the
  stage whose turn it is (``observation["next_stage"]``), so ``action_space.sample()`` is
  always a valid action. That entry alone is accepted too (an array, a skill's index or
  its name). A step at a stage with both acts first, then selects, as the learning loop
  does.
* Observation space: ``Dict`` with one unbounded ``Box`` per stage (zeros until the stage
  is observed), ``observed`` (MultiBinary, one flag per stage in graph order) and
  ``next_stage`` (Discrete: the index of the next stage in ``TaskEnv.action_stages``, or
  its length once the episode is over).
* Dimension names and units: a ``Box`` carries neither, so
  ``env.metadata["observation_dimensions"]`` (also ``info["dimensions"]`` from
  ``reset``) gives, per stage, the ``names`` of its Box's entries and their ``units``
  (the task file's ``stages.*.units``; ``""`` where it declares none);
  ``metadata["action_dimensions"]`` does the same for the action Boxes.
* Reward: the sum of the task's rewards R_n(x_n) over the stages observed by the step —
  the paper's rewards, so an episode's return is the total reward [`tddp.learn`][tddp.learn]
  records.
* ``terminated`` once every stage is observed that the episode reaches (the stages of
  skills not chosen and of branches that did not happen are never observed); a broken
  episode (the environment raised [`tddp.EpisodeFailure`][tddp.EpisodeFailure])
  terminates with ``failure_reward`` and ``info["failure"]`` holding the reason.
  ``info["skill"]`` names the skill a selecting step chose.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tddp.core.errors import MissingExtra

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:
    raise MissingExtra("tddp.gymnasium_env", "gymnasium", "gymnasium") from None

from tddp.core.cursor import EpisodeCursor
from tddp.core.errors import EpisodeFailure, TddpError
from tddp.core.task import Task, load_task


class TaskEnv(gymnasium.Env):
    """A tddp task, executed by its environment plugin, behind Gymnasium's API.

    Args:
        task: a [`tddp.Task`][tddp.Task], a task file's path or a task definition (mapping).
        failure_reward: the reward of the step at which an episode fails.
        environment: an environment block overriding the task's own.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        task: Task | str | Path | Mapping[str, Any],
        failure_reward: float = 0.0,
        environment: Mapping[str, Any] | None = None,
    ):
        self.task = task if isinstance(task, Task) else load_task(task)
        if environment is None and self.task.spec.environment is None:
            raise TddpError(
                f"task {self.task.name!r} has no environment block: a Gymnasium "
                "environment needs one to execute actions"
            )
        self._block = environment
        self.failure_reward = float(failure_reward)
        graph = self.task.graph
        self.stage_names: list[str] = list(graph.order)
        #: Selecting stage -> its skills, in the order of ``select`` (the Discrete indices).
        self.skills: dict[str, tuple[str, ...]] = {
            name: info.branches for name, info in graph.branchings.items() if info.selection
        }
        self.action_stages: list[str] = [
            s for s in graph.order if graph.stages[s].action_dim or s in self.skills
        ]
        if not self.action_stages:
            raise TddpError(f"task {self.task.name!r} has no stage with an action or a selection")
        self.action_space = spaces.Dict({name: self._space(name) for name in self.action_stages})
        states = {
            name: spaces.Box(-np.inf, np.inf, shape=(graph.stages[name].dim,), dtype=np.float64)
            for name in self.stage_names
        }
        self.observation_space = spaces.Dict(
            {
                **states,
                "observed": spaces.MultiBinary(len(self.stage_names)),
                "next_stage": spaces.Discrete(len(self.action_stages) + 1),
            }
        )
        #: Stage -> its observation Box's entries: ``names`` and ``units`` ("" where none).
        self.observation_dimensions = {
            name: _dimensions(graph.stages[name], graph.stages[name].context.state_names)
            for name in self.stage_names
        }
        self.metadata = {
            **type(self).metadata,
            "observation_dimensions": self.observation_dimensions,
            "action_dimensions": {
                name: _dimensions(graph.stages[name], graph.stages[name].action_names)
                for name in self.action_stages
                if graph.stages[name].action_dim
            },
        }
        self._env = None
        self._cursor = EpisodeCursor(graph, None)
        self._over = True

    def _space(self, stage: str) -> spaces.Space:
        info = self.task.graph.stages[stage]
        box = None
        if info.action_dim:
            box = spaces.Box(
                low=info.action_bounds[:, 0], high=info.action_bounds[:, 1], dtype=np.float64
            )
        if stage not in self.skills:
            return box
        skill = spaces.Discrete(len(self.skills[stage]))
        return skill if box is None else spaces.Dict({"action": box, "skill": skill})

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self._env is None:
            self._env = self.task.environment(self._block)
            self._cursor = EpisodeCursor(self.task.graph, self._env)
        env_seed = int(self.np_random.integers(0, 2**32 - 1))
        self._over = False
        try:
            self._cursor.reset(env_seed)
        except EpisodeFailure as failure:
            raise TddpError(f"the environment failed at reset: {failure.reason}") from failure
        dimensions = {stage: dict(entry) for stage, entry in self.observation_dimensions.items()}
        info = {"seed": env_seed, "stage_rewards": {}, "dimensions": dimensions}  # new each time
        return self._observation(), info

    def step(self, action):
        if self._over:
            raise TddpError("step() after the episode ended: call reset() first")
        cursor = self._cursor
        stage = cursor.next_stage()
        vector, skill = self._action_of(stage, action)
        info: dict[str, Any] = {"stage": stage}
        observed: dict[str, np.ndarray] = {}
        try:
            if vector is not None:
                observed.update(cursor.act(stage, vector))
            if skill is not None:
                info["skill"] = skill
                observed.update(cursor.select(stage, skill))
            rewards = cursor.rewards(observed)
            info["stage_rewards"] = rewards
            if cursor.next_stage() is None:
                self._over = True
                cursor.finish()
        except EpisodeFailure as failure:
            self._over = True
            info["failure"] = failure.reason
            return self._observation(), self.failure_reward, True, False, info
        return self._observation(), float(sum(rewards.values())), self._over, False, info

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None

    # -- helpers ---------------------------------------------------------------------------
    def _action_of(self, stage: str, action) -> tuple[np.ndarray | None, str | None]:
        """The action vector and the skill of ``stage`` (each None where it has none)."""
        if isinstance(action, Mapping) and stage in action:
            action = action[stage]
        elif isinstance(action, Mapping) and (
            set(action) - {"action", "skill"} or stage not in self.skills
        ):
            raise TddpError(
                f"action: the next action stage is {stage!r}, which the action "
                f"(keys {sorted(action)}) does not contain"
            )
        space = self.action_space[stage]
        if isinstance(space, spaces.Discrete):
            return None, self._skill_of(stage, action)
        if isinstance(space, spaces.Dict):
            if not isinstance(action, Mapping) or set(action) != {"action", "skill"}:
                raise TddpError(
                    f"action of stage {stage!r}: expected a mapping with 'action' (its "
                    f"{len(space['action'].low)} value(s)) and 'skill' (the index of one of "
                    f"{list(self.skills[stage])}), got {action!r}"
                )
            return self._vector_of(stage, action["action"], space["action"]), self._skill_of(
                stage, action["skill"]
            )
        return self._vector_of(stage, action, space), None

    def _skill_of(self, stage: str, skill) -> str:
        skills = self.skills[stage]
        if isinstance(skill, str) and skill in skills:
            return skill
        index = np.asarray(skill)
        if index.shape == () and index.dtype.kind in "iu" and 0 <= int(index) < len(skills):
            return skills[int(index)]
        raise TddpError(
            f"skill of stage {stage!r}: expected the index (0 to {len(skills) - 1}) or the "
            f"name of one of {list(skills)}, got {skill!r}"
        )

    def _vector_of(self, stage: str, action, space: spaces.Box) -> np.ndarray:
        """The task's action check (`StageInfo.check_action`): the vector within bounds."""
        return self.task.graph.stages[stage].check_action(action)

    def _observation(self) -> dict[str, Any]:
        graph, states = self.task.graph, self._cursor.states
        out: dict[str, Any] = {
            name: states.get(name, np.zeros(graph.stages[name].dim)).astype(np.float64)
            for name in self.stage_names
        }
        out["observed"] = np.array([name in states for name in self.stage_names], np.int8)
        following = self._cursor.next_stage()
        out["next_stage"] = (
            len(self.action_stages) if following is None else self.action_stages.index(following)
        )
        return out


def _dimensions(info, names: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """A stage's Box entries ``names`` and their ``units`` (the task's ``units:``, or "")."""
    units = getattr(info.spec, "units", None) or {}
    return {"names": tuple(names), "units": tuple(units.get(n, "") for n in names)}
