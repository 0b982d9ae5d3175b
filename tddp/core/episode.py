"""One episode: plan at each stage with an action, act, observe, learn, record (Sec. II-G).

Every episode's seeds derive from the run's root seed and the episode's index (numpy
``SeedSequence(seed, spawn_key=(index,))``, `episode_seeds`), so an episode run again
gives what it gave the first time. `run_episode` runs three named steps around an
`EpisodeTrace`: `act` (plan and step the stages through an
`tddp.core.cursor.EpisodeCursor`), `learn` (the learned models' ``update``) and, when
the episode has a database row, `EpisodeWriter.write` (the episode in one transaction); an
episode interrupted midway leaves nothing but its ``running`` row, and is redone from
its start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tddp.core import layout
from tddp.core.cursor import EpisodeCursor
from tddp.core.database import Database
from tddp.core.errors import EpisodeFailure
from tddp.core.faults import blamed
from tddp.core.graph import Graph
from tddp.core.problem import Plan
from tddp.core.protocols import StatefulPlanner
from tddp.core.task import Task


@dataclass
class EpisodeResult:
    """What one episode did: its index and environment seed, ``"done"`` or ``"failed"``
    (and why), its total reward (``None`` when it failed) and its seconds."""

    index: int
    seed: int
    status: str
    total_reward: float | None
    reason: str | None = None
    seconds: float = 0.0
    plan_seconds: float = 0.0


@dataclass
class EpisodeTrace:
    """An episode as it runs: the cursor (states, actions, skills), the rewards, the
    branches its bifurcations took, the planner's carried state and how it ended."""

    cursor: EpisodeCursor
    status: str = "done"
    reason: str | None = None
    rewards: dict[str, float] = field(default_factory=dict)
    outcomes: dict[str, list[str]] = field(default_factory=dict)
    carried: dict[str, np.ndarray] | None = None
    plan_seconds: float = 0.0

    def fail(self, failure: EpisodeFailure) -> None:
        self.status, self.reason = "failed", failure.reason

    @property
    def total(self) -> float | None:
        """The total reward of a done episode; ``None`` for a failed one."""
        return float(sum(self.rewards.values())) if self.status == "done" else None


def episode_seeds(seed: int, index: int) -> tuple[int, np.random.SeedSequence]:
    """(environment seed, planner seed sequence) of episode ``index`` of a run."""
    sequence = np.random.SeedSequence(seed, spawn_key=(index,))
    env_seed = int(sequence.generate_state(1, dtype=np.uint32)[0])
    return env_seed, sequence.spawn(1)[0]


class EpisodeWriter:
    """Writes one episode to its database row: each plan as it is made, the rest at the end."""

    def __init__(self, database: Database, episode_id: int):
        self.database = database
        self.episode_id = episode_id

    def plan(self, stage: str, plan: Plan) -> None:
        value = plan.value if math.isfinite(plan.value) else float("nan")
        self.database.record_plan(
            self.episode_id, stage, plan.planner or "?", value, plan.seconds, plan.iterations
        )

    def keep_planner_state(self, planner, trace: EpisodeTrace) -> None:
        """The planner's ``state()`` into ``trace.carried``; one it cannot give fails the
        episode. A planner that is not a `StatefulPlanner` (one that does not derive
        from `tddp.Planner` and lacks ``state`` or ``restore``) carries nothing."""
        if not isinstance(planner, StatefulPlanner):
            return
        try:
            with blamed("planner", planner, "state()"):
                trace.carried = _state_arrays(planner.state())
        except EpisodeFailure as failure:
            trace.fail(failure)
            trace.carried = None

    def write(self, graph: Graph, trace: EpisodeTrace) -> None:
        """The observations, actions, rewards, branches and carried state; then the end."""
        database, episode_id, cursor = self.database, self.episode_id, trace.cursor
        if trace.carried is not None:
            database.record_state(episode_id, "planner", trace.carried)
        for name in graph.order:
            if name in cursor.states:
                database.record_observation(
                    episode_id,
                    name,
                    cursor.states[name],
                    cursor.actions.get(name),
                    trace.rewards.get(name),
                )
        for name, skill in cursor.selected.items():
            database.record_branch(episode_id, name, "selection", [skill])
        for name, taken in trace.outcomes.items():
            database.record_branch(episode_id, name, "bifurcation", taken)
        database.finish_episode(
            episode_id, trace.status, reason=trace.reason, total_reward=trace.total
        )


def run_episode(
    task: Task,
    env,
    database: Database | None,
    index: int,
    seed: int,
    planner=None,
    episode_id: int | None = None,
    *,
    update: bool = True,
    record: Database | None = None,
) -> EpisodeResult:
    """One episode: at each stage with an action, plan from the observed states and act.

    The planner reads ``database``; the episode is written to ``record`` (default
    ``database``) under ``episode_id`` (none: not written). ``update=False`` leaves the
    models as they are (test episodes of an off-line experiment, planned with models
    learned beforehand).
    """
    record = database if record is None else record
    writer = (
        EpisodeWriter(record, episode_id) if record is not None and episode_id is not None else None
    )
    env_seed, planner_seed = episode_seeds(seed, index)
    rng = np.random.default_rng(planner_seed)
    began = time.perf_counter()
    trace = act(task, env, env_seed, rng, database, planner, writer)
    # The models learn before the episode is recorded, so that an update a model refuses
    # is recorded as the episode's failure (a resumed run's warm start then meets it too).
    learn(task.graph, trace, update)
    if writer is not None:
        writer.keep_planner_state(planner if planner is not None else task.planner(), trace)
        writer.write(task.graph, trace)
    return EpisodeResult(
        index,
        env_seed,
        trace.status,
        trace.total,
        trace.reason,
        time.perf_counter() - began,
        trace.plan_seconds,
    )


def act(
    task: Task,
    env,
    env_seed: int,
    rng: np.random.Generator,
    database: Database | None,
    planner=None,
    writer: EpisodeWriter | None = None,
) -> EpisodeTrace:
    """Reset, then plan and act (and select) at each stage whose turn it is, to the end.

    A failure of the environment, a plugin or a missing stage ends the episode as
    ``failed``; the rewards of what was observed are kept where they can be computed.
    """
    cursor = EpisodeCursor(task.graph, env)
    trace = EpisodeTrace(cursor)
    try:
        cursor.reset(env_seed)
        while (stage := cursor.next_stage()) is not None:
            others = {s: v for s, v in cursor.states.items() if s != stage}
            plan = task.plan(
                stage, cursor.states[stage], database, observed=others, rng=rng, planner=planner
            )
            trace.plan_seconds += plan.seconds
            if writer is not None:
                writer.plan(stage, plan)
            if task.graph.stages[stage].action_dim:
                cursor.act(stage, task.action_vector(stage, plan.actions[stage]))
            if stage in cursor.selecting:
                cursor.select(stage, plan.selections[stage])
        cursor.finish()
        trace.rewards = cursor.rewards()
    except EpisodeFailure as failure:
        trace.fail(failure)
        try:
            trace.rewards = cursor.rewards()
        except EpisodeFailure:
            trace.rewards = {}
    return trace


def learn(graph: Graph, trace: EpisodeTrace, update: bool = True) -> None:
    """The learned models' ``update`` from the episode's samples (``update=True``), and
    the branches its bifurcations took (``trace.outcomes``); a refused update fails it."""
    states, actions = trace.cursor.states, trace.cursor.actions
    for process in graph.processes:
        if (
            update
            and process.model.learned
            and process.output in states
            and all(
                s in states and (not graph.stages[s].action_dim or s in actions)
                for s in process.inputs
            )
        ):
            x = process.assemble(states, actions, batch=1)
            where = f"process {process.context.name} (update)"
            _update(process.model, where, x, states[process.output][None], trace)
    trace.outcomes = bifurcation_outcomes(graph, states, actions, trace.status)
    for name, taken in trace.outcomes.items():
        info = graph.branchings[name]
        if update and getattr(info.model, "learned", False):
            x = layout.assemble(info.state_slices, info.action_slices, states, actions, 1)
            y = np.array([[float(b in taken) for b in info.branches]])
            _update(info.model, f"bifurcation {name!r} (update)", x, y, trace)


def bifurcation_outcomes(
    graph: Graph,
    states: Mapping[str, np.ndarray],
    actions: Mapping[str, np.ndarray],
    status: str,
) -> dict[str, list[str]]:
    """The branches each bifurcation reached in the episode took (possibly none); a
    failed episode that reached none of them says nothing and is left out."""
    out = {}
    for name, info in graph.branchings.items():
        if info.selection or name not in states:
            continue
        if graph.stages[name].action_dim and name not in actions:
            continue
        taken = [b for b in info.branches if b in states]
        if taken or status == "done":
            out[name] = taken
    return out


def _update(model, where: str, x: np.ndarray, y: np.ndarray, trace: EpisodeTrace) -> None:
    try:
        with blamed("model", model, where):
            model.update(x, y)
    except EpisodeFailure as failure:
        trace.fail(failure)


def _state_arrays(state) -> dict[str, np.ndarray] | None:
    """A planner's ``state()`` as {name: numeric array}; anything else is the planner's fault."""
    if state is None:
        return None
    if not isinstance(state, Mapping):
        raise TypeError(f"state() returned {type(state).__name__}, not {{name: array}}")
    arrays = {str(key): np.asarray(value) for key, value in state.items()}
    for key, array in arrays.items():
        if array.dtype.kind not in "biuf":  # objects would need pickle, which tddp never uses
            raise TypeError(f"state() entry {key!r} is not numeric (dtype {array.dtype})")
    return arrays
