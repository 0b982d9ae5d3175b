"""The ``zoom`` planner: a grid search that zooms in on its best point.

tddp experiment examples/tutorial-4/compare.yaml --plugins examples/tutorial-4/zoom.py
"""

import itertools

import numpy as np
from pydantic import Field

import tddp


@tddp.planner("zoom")
class Zoom(tddp.Planner):
    """Scores a grid over the action bounds in one batch, then a finer grid around the best.

    Each round evaluates ``points`` values per action dimension (points^K candidates for
    K action dimensions in all), so it suits tasks with few actions.
    """

    class Config(tddp.PluginConfig):
        points: int = Field(9, ge=2, description="Grid points per action dimension.")
        rounds: int = Field(4, ge=1, description="Grids, each around the last one's best.")
        shrink: float = Field(0.25, gt=0, lt=1, description="Each grid's span / the last one's.")

    def plan(self, problem, database, rng):
        low, high = problem.bounds[:, 0], problem.bounds[:, 1]
        center, span = (low + high) / 2, high - low
        best, value = center, -np.inf
        for _ in range(self.config.rounds):
            axes = [
                np.linspace(c - s / 2, c + s / 2, self.config.points)
                for c, s in zip(center, span, strict=True)
            ]
            grid = problem.clip(np.array(list(itertools.product(*axes))))
            scores = problem.evaluate(grid, gradient=False).value  # J (Eq. 1) for each, (B,)
            if scores.max() > value:
                best, value = grid[int(np.argmax(scores))], float(scores.max())
            center, span = best, span * self.config.shrink
        return problem.to_plan(best, value, iterations=self.config.rounds, planner="zoom")
