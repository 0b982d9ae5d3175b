"""One episode: plan at each stage with an action, act, observe, learn, record (Sec. II-G).

Every episode's seeds derive from the run's root seed and the episode's index (numpy
``SeedSequence(seed, spawn_key=(index,))``, `episode_seeds`), so an episode run again
gives what it gave the first time. `run_episode` writes a finished episode to the
database in one transaction; an episode interrupted midway leaves nothing but its
``running`` row, and is redone from its start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from tddp.core import layout
from tddp.core.branching import bifurcation_outcomes, not_taken
from tddp.core.database import Database
from tddp.core.errors import EpisodeFailure, PluginFault, TddpError
from tddp.core.faults import blamed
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


def episode_seeds(seed: int, index: int) -> tuple[int, np.random.SeedSequence]:
    """(environment seed, planner seed sequence) of episode ``index`` of a run."""
    sequence = np.random.SeedSequence(seed, spawn_key=(index,))
    env_seed = int(sequence.generate_state(1, dtype=np.uint32)[0])
    return env_seed, sequence.spawn(1)[0]


def _stage_rewards(task: Task, states: Mapping[str, np.ndarray]) -> dict[str, float]:
    out = {}
    for name, state in states.items():
        reward = task.graph.stages[name].reward
        if reward is not None:
            with blamed("reward", reward, f"stage {name!r}"):
                value = np.asarray(reward.value(state[None]), float).reshape(-1)
                if value.shape != (1,) or not math.isfinite(value[0]):
                    # SQLite would store a NaN total as NULL: a done episode without reward.
                    raise ValueError(f"value() of one state returned {value.tolist()}")
            out[name] = float(value[0])
    return out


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
    ``database``). ``update=False`` leaves the models as they are (test episodes of an
    off-line experiment, planned with models learned beforehand).
    """
    record = database if record is None else record
    env_seed, planner_seed = episode_seeds(seed, index)
    rng = np.random.default_rng(planner_seed)
    began = time.perf_counter()
    graph = task.graph
    states: dict[str, np.ndarray] = {}
    actions: dict[str, np.ndarray] = {}
    plan_seconds = 0.0
    status, reason = "done", None
    selected: dict[str, str] = {}
    selecting = {s for s, info in graph.branchings.items() if info.selection}
    rewards: dict[str, float] = {}
    carried = None
    try:
        with blamed("environment", env, "reset"):
            observed = env.reset(env_seed)
        states.update(_checked(observed, graph, "reset"))
        while True:
            pending = [
                s
                for s in graph.order
                if s in states
                and (
                    (graph.stages[s].action_dim and s not in actions)
                    or (s in selecting and s not in selected)
                )
            ]
            if not pending:
                break
            stage = pending[0]
            others = {s: v for s, v in states.items() if s != stage}
            plan = task.plan(
                stage, states[stage], database=database, observed=others, rng=rng, planner=planner
            )
            plan_seconds += plan.seconds
            if record is not None and episode_id is not None:
                value = plan.value if math.isfinite(plan.value) else float("nan")
                record.record_plan(
                    episode_id, stage, plan.planner or "?", value, plan.seconds, plan.iterations
                )
            if graph.stages[stage].action_dim:
                action = task.action_vector(stage, plan.actions[stage])
                actions[stage] = action
                with blamed("environment", env, f"step({stage})"):
                    observed = env.step(stage, action)
                states.update(_checked(observed, graph, f"step({stage})"))
            if stage in selecting:
                selected[stage] = plan.selections[stage]
                states.update(
                    _checked(_select(env, stage, selected[stage]), graph, f"select({stage})")
                )
        skipped = not_taken(graph, states, selected)
        missing = [s for s in graph.order if s not in states and s not in skipped]
        if missing:
            raise EpisodeFailure(f"the episode ended without observing {missing}")
        rewards = _stage_rewards(task, states)
    except EpisodeFailure as failure:
        status, reason = "failed", failure.reason
        # The rewards of what was observed are kept where they can be computed.
        rewards = _safe_rewards(task, states)
    # The models learn before the episode is recorded, so that an update a model refuses
    # is recorded as the episode's failure (a resumed run's warm start then meets it too).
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
            try:
                with blamed("model", process.model, f"process {process.context.name} (update)"):
                    process.model.update(x, states[process.output][None])
            except EpisodeFailure as failure:
                status, reason = "failed", failure.reason
    outcomes = bifurcation_outcomes(graph, states, actions, status)
    for name, taken in outcomes.items():
        info = graph.branchings[name]
        if update and getattr(info.model, "learned", False):
            x = layout.assemble(info.state_slices, info.action_slices, states, actions, 1)
            try:
                with blamed("model", info.model, f"bifurcation {name!r} (update)"):
                    info.model.update(x, np.array([[float(b in taken) for b in info.branches]]))
            except EpisodeFailure as failure:
                status, reason = "failed", failure.reason
    if record is not None and episode_id is not None:
        active = planner if planner is not None else task.planner()
        if getattr(active, "state", None) is not None:
            try:
                with blamed("planner", active, "state()"):
                    carried = _state_arrays(active.state())
            except EpisodeFailure as failure:
                status, reason, carried = "failed", failure.reason, None
    total = float(sum(rewards.values())) if status == "done" else None
    if record is not None and episode_id is not None:
        if carried is not None:
            record.record_state(episode_id, "planner", carried)
        for name in graph.order:
            if name in states:
                record.record_observation(
                    episode_id, name, states[name], actions.get(name), rewards.get(name)
                )
        for name, skill in selected.items():
            record.record_branch(episode_id, name, "selection", [skill])
        for name, taken in outcomes.items():
            record.record_branch(episode_id, name, "bifurcation", taken)
        record.finish_episode(episode_id, status, reason=reason, total_reward=total)
    return EpisodeResult(
        index, env_seed, status, total, reason, time.perf_counter() - began, plan_seconds
    )


def _select(env, stage: str, skill: str) -> dict[str, np.ndarray]:
    try:
        with blamed("environment", env, f"select({stage})"):
            return env.select(stage, skill)
    except PluginFault as fault:
        if isinstance(fault.__cause__, NotImplementedError):
            # An environment without skills for a task with selections: the run's error.
            raise TddpError(str(fault.__cause__)) from None
        raise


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


def _safe_rewards(task: Task, states: Mapping[str, np.ndarray]) -> dict[str, float]:
    try:
        return _stage_rewards(task, states)
    except EpisodeFailure:
        return {}


def _checked(observed, graph, where: str) -> dict[str, np.ndarray]:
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
