"""``episode_cma``: model-free CMA-ES on episode rewards — the sample-efficiency baseline.

No model is queried. Each episode executes one candidate of a CMA-ES search (pycma
ask/tell) over the episode's whole action sequence, and the search is told the episode's
total reward. The search state is a function of the database alone: every plan replays
the finished episodes (in index order, candidate k = episode k) through a search seeded
with ``seed``, so resumed runs propose exactly what an uninterrupted run would, and the
planner needs no carried state.

``policy: open_loop`` searches the action vector itself (the same actions whatever the
start state); ``policy: linear`` searches a policy linear in the first action stage's
state, a = clip(a₀ + Θ·(x − x_mid)/x_range), for tasks whose start state varies.

The search is over continuous actions only: a task that selects among two or more skills
(``select:``) is refused when the planner is built, naming the selecting stages (plan it
with gd, cma or ilqr, or run the baseline on a one-skill variant of the task).
"""

from __future__ import annotations

import warnings
from typing import Literal

import cma
import numpy as np
from pydantic import Field

from tddp.core.errors import TddpError
from tddp.core.protocols import Planner
from tddp.core.registry import PluginConfig, planner


@planner("episode_cma")
class EpisodeCMAPlanner(Planner):
    """CMA-ES over whole-episode action sequences, told the episodes' total rewards."""

    #: Plans without models: Task.plan must not fall back to random actions for it.
    model_free = True

    class Config(PluginConfig):
        policy: Literal["open_loop", "linear"] = Field(
            default="open_loop",
            description="open_loop: search the actions; linear: search a policy linear in "
            "the first action stage's state.",
        )
        population: int | None = Field(
            default=None, ge=2, le=1000, description="Population size (default pycma's)."
        )
        sigma: float = Field(
            default=0.3, gt=0, le=10, description="Initial step, in units of each range."
        )
        seed: int = Field(default=0, ge=0, lt=2**31 - 1, description="pycma's seed.")
        failure_reward: float | None = Field(
            default=None,
            description="What a failed episode tells the search (default: the lowest total "
            "reward seen so far, 0 before any).",
        )

    def __init__(self, config, task=None):
        super().__init__(config, task)
        graph = getattr(task, "graph", None)
        selecting = [
            f"{name!r} (one of {list(info.branches)})"
            for name, info in (graph.branchings.items() if graph is not None else ())
            if info.selection and len(info.branches) > 1
        ]
        if selecting:
            raise TddpError(
                f"the episode_cma planner searches continuous actions only, but task "
                f"{task.name!r} selects a skill at {', '.join(selecting)}; plan it with gd, "
                "cma or ilqr, or run episode_cma on a variant that selects one skill"
            )
        self._search = None
        self._told: list[tuple[int, float | None]] = []
        self._asked: list[np.ndarray] = []

    # -- the search, replayed from the database ---------------------------------------------
    def _layout(self, problem) -> tuple[str, int, int]:
        graph = problem.graph
        first = next(s for s in graph.order if graph.stages[s].action_dim)
        sequence = graph.action_stages(first)
        actions = sum(graph.stages[s].action_dim for s in sequence)
        state = graph.stages[first].dim if self.config.policy == "linear" else 0
        return first, actions, actions * (1 + state)

    def _fresh(self, width: int):
        options = {"seed": self.config.seed + 1, "verbose": -9, "bounds": None}
        if self.config.population is not None:
            options["popsize"] = self.config.population
        # pycma refuses 1-D searches; a 2nd, ignored coordinate keeps the same search.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return cma.CMAEvolutionStrategy(np.zeros(max(width, 2)), self.config.sigma, options)

    def _finished(self, database) -> list[tuple[int, float | None]]:
        if database is None:
            return []
        return [
            (row.index, row.total_reward if row.status == "done" else None)
            for row in database.episodes()
            if row.status in ("done", "failed")
        ]

    def _candidate(self, width: int, finished: list[tuple[int, float | None]]) -> np.ndarray:
        if self._search is None or self._told != finished[: len(self._told)]:
            self._search, self._told, self._asked = self._fresh(width), [], []
        told = list(self._told)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for item in finished[len(told) :]:
                if not self._asked:
                    self._asked = list(self._search.ask())
                    self._scores: list[float | None] = []
                self._scores.append(item[1])
                told.append(item)
                if len(self._scores) == len(self._asked):
                    rewards = [r for _, r in told if r is not None]
                    floor = self.config.failure_reward
                    if floor is None:
                        floor = min(rewards) if rewards else 0.0
                    values = [floor if r is None else r for r in self._scores]
                    self._search.tell(self._asked, [-v for v in values])  # pycma minimises
                    self._asked = []
            if not self._asked:
                self._asked = list(self._search.ask())
                self._scores = []
        self._told = told
        return np.asarray(self._asked[len(self._scores)])[:width]

    # -- planning ----------------------------------------------------------------------------
    def plan(self, problem, database, rng):
        graph, belief = problem.graph, problem.belief
        first, actions, width = self._layout(problem)
        sequence = graph.action_stages(first)
        bounds = np.concatenate([graph.stages[s].action_bounds for s in sequence])
        low, side = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
        theta = self._candidate(width, self._finished(database))
        offset = theta[:actions]  # units of each range, centred on the box
        flat = low + side * (0.5 + offset)
        if self.config.policy == "linear":
            info = graph.stages[first]
            x = belief[first][0] if first in belief else None
            if x is None:
                raise TddpError(f"episode_cma: the state of stage {first!r} is not known")
            scale = np.diff(info.context.state_bounds, axis=1)[:, 0]
            middle = info.context.state_bounds.mean(axis=1)
            known = np.isfinite(scale) & (scale > 0)
            z = np.where(known, (x - np.where(known, middle, 0)) / np.where(known, scale, 1), 0)
            gains = theta[actions:].reshape(actions, -1)
            flat = flat + side * (gains @ z)
        flat = np.clip(flat, low, bounds[:, 1])
        # This plan's stages in the episode's sequence (not a contiguous run of it where
        # parallel branches act).
        offsets = np.cumsum([0] + [graph.stages[s].action_dim for s in sequence])
        place = {s: slice(offsets[i], offsets[i + 1]) for i, s in enumerate(sequence)}
        mine = np.concatenate([flat[place[s]] for s in problem.plan_stages])
        # No model predicts J here: the value is unknown (NaN, ``null`` in JSON).
        return problem.to_plan(mine, float("nan"), iterations=0, planner="episode_cma")
