"""``gd``: the paper's planner — reference states, PlanGD/StepGD and exploration noise."""

from __future__ import annotations

import numpy as np

from tddp.core.protocols import Planner
from tddp.core.registry import planner
from tddp.core.task import Plan, Problem
from tddp.plugins.planners.batches import check_budget
from tddp.plugins.planners.gd.actions import choose_actions
from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.references import ReferenceSearch
from tddp.plugins.planners.gd.training import ReferenceTraining, train_references


@planner("gd")
class GradientPlanner(Planner):
    """Reference search (Alg. 3), then PlanGD (Alg. 2) over StepGD (Alg. 1), then noise.

    The reference points persist between plans (`state` / `restore`).
    """

    Config = GradientConfig

    def __init__(self, config: GradientConfig, task=None):
        super().__init__(config, task)
        check_budget(task, "gd")
        self.search: ReferenceSearch | None = None
        if config.references and task is not None:
            self.search = self._new_search(task.graph)

    def _new_search(self, graph) -> ReferenceSearch:
        config = self.config
        return ReferenceSearch(graph, config.points, config.reference_weight, config.reference_step)

    def state(self) -> dict[str, np.ndarray]:
        """The reference states kept between plans (persisted by the learning loop)."""
        return self.search.state() if self.search is not None else {}

    def restore(self, state) -> None:
        if self.search is not None:
            self.search.restore(state)

    def train_references(
        self, task, database, rng: np.random.Generator, passes: int, tolerance: float
    ) -> ReferenceTraining | None:
        """Train the reference points on ``database``'s episodes before planning, as the
        on-line loop would have, at most ``passes`` passes over them
        (`tddp.plugins.planners.gd.training`); ``None`` without references
        (`tddp.core.protocols.ReferenceTrainer`)."""
        if not self.config.references:
            return None
        if self.search is None or self.search.graph is not task.graph:
            self.search = self._new_search(task.graph)
        return train_references(task, self.search, self.config, database, rng, passes, tolerance)

    def training_options(self) -> dict:
        """The options `train_references` reads: two planners equal in these (and in the
        task's models) train the same references from the same database and seed."""
        config = self.config
        names = ("references", "points", "reference_weight", "reference_step", "init_samples",
                 "database_points", "random_points", "reference_rounds")  # fmt: skip
        return {name: getattr(config, name) for name in names}

    def plan(self, problem: Problem, database, rng: np.random.Generator) -> Plan:
        if self.config.references and (
            self.search is None or self.search.graph is not problem.graph
        ):
            self.search = self._new_search(problem.graph)
        actions, value, iterations, info = choose_actions(
            problem, self.config, rng, self.search, database
        )
        return problem.to_plan(actions, value, iterations=iterations, planner="gd", info=info)
