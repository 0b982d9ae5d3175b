"""Reference states trained on a database's episodes, as the on-line loop would train them.

In an on-line run the reference points move a little before every plan (`update_references`:
points replaced by database samples and random ones, then ``reference_rounds`` StepGDRef
sweeps, Alg. 3), so after many episodes they have converged. A planner that starts from
models learned beforehand (the off-line Fig. 7) starts with fresh random references instead.
`train_references` replays the database's episodes through that same update: for every
finished episode, in index order, and every stage with an action, the reference update runs
from the episode's observed state at that stage (pinned, as the on-line loop pins it), with
the whole database as its sample source. One *round* is one pass over every episode;
rounds repeat until the best reference point of every stage the replay never pins moves by
less than ``tolerance`` (as a fraction of its reference box, the largest over dimensions and
stages) from one round to the next, or ``rounds`` have run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tddp.core.errors import TddpError
from tddp.plugins.planners.gd.actions import update_references
from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.references import MIN_BOX_SIDE, ReferenceSearch


@dataclass
class ReferenceTraining:
    """What `train_references` did.

    ``movement[r]`` is the largest move of a best reference point (fraction of its box,
    over the dimensions and ``stages``) in round ``r + 1``: from the end of the round
    before, or, in the first round, from the point as its first update left it.
    ``stages`` are the stages measured (those the replay never pins); ``updates`` the
    reference updates run (one per episode and action stage whose models could predict).
    """

    rounds: int = 0
    converged: bool = False
    movement: list[float] = field(default_factory=list)
    stages: list[str] = field(default_factory=list)
    updates: int = 0
    episodes: int = 0

    def as_dict(self) -> dict:
        return {
            "rounds": self.rounds,
            "converged": self.converged,
            "movement": list(self.movement),
            "stages": list(self.stages),
            "updates": self.updates,
            "episodes": self.episodes,
        }


def _replay_steps(task, database) -> list[tuple[str, np.ndarray, dict[str, np.ndarray]]]:
    """(stage, observed state, earlier observed states) of every finished episode's action
    stages, in episode order and the graph's order."""
    graph = task.graph
    steps = []
    for row in database.episodes("done"):
        observed = database.observations(row.id)
        seen: dict[str, np.ndarray] = {}
        for name in graph.order:
            obs = observed.get(name)
            if obs is None or obs.state is None:
                continue
            state = np.asarray(obs.state, float).reshape(-1)
            if state.shape != (graph.stages[name].dim,):
                continue
            if graph.stages[name].action_dim and obs.action is not None:
                steps.append((name, state, dict(seen)))
            seen[name] = state
    return steps


def _sides(search: ReferenceSearch, stage: str) -> np.ndarray:
    return np.maximum(np.diff(search.box(stage), axis=1)[:, 0], MIN_BOX_SIDE)


def train_references(
    task,
    search: ReferenceSearch,
    options: GradientConfig,
    database,
    rng: np.random.Generator,
    rounds: int,
    tolerance: float,
) -> ReferenceTraining:
    """Replay ``database``'s episodes through the on-line reference update (module doc).

    Args:
        task: the task whose models (already learned, e.g. by a warm start) predict.
        search: the reference points to train (changed in place).
        options: the planner's options (database and random points, StepGDRef rounds).
        database: the episodes replayed, also the source of database samples.
        rng: the random generator of the replay (random points, probe actions).
        rounds: most passes over the episodes (>= 1).
        tolerance: a pass that moves no best point by this fraction of its box ends it.
    """
    if rounds < 1:
        raise TddpError(f"reference training needs rounds >= 1, got {rounds}")
    if not tolerance >= 0:
        raise TddpError(f"reference training needs tolerance >= 0, got {tolerance}")
    out = ReferenceTraining()
    steps = _replay_steps(task, database)
    out.episodes = len(database.episodes("done"))
    if not steps:
        return out
    previous: dict[str, np.ndarray] = {}  # best points at the end of the last round
    pinned_ever: set[str] = set()
    touched: set[str] = set()
    for _ in range(rounds):
        for stage, state, earlier in steps:
            belief = task.belief(stage, state, earlier)
            choice = task.selection_choices(stage)[0]
            problem = task.problem(stage, belief, choice)
            if not problem.ready or problem.dim == 0:
                continue
            probe = problem.random(rng, max(options.init_samples, 1))
            update_references(problem, search, options, database, rng, probe)
            out.updates += 1
            pinned_ever.update(search.pinned)
            touched.update(search.stages)
            for name in search.stages:  # a stage's first point: where round 1 starts
                previous.setdefault(name, search.best(name).copy())
        out.rounds += 1
        free = sorted(s for s in touched - pinned_ever if s in search.points)
        out.stages = free
        if not free:
            break  # nothing to measure: every stage the replay touched is pinned
        best = {s: search.best(s).copy() for s in free}
        move = max(float(np.max(np.abs(best[s] - previous[s]) / _sides(search, s))) for s in free)
        out.movement.append(move)
        previous = best
        if out.rounds > 1 and move < tolerance:
            out.converged = True
            break
    return out
