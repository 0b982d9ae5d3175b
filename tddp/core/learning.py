"""The on-line learning loop: plan, act, observe, learn (Sec. II-G, IV-B).

Every episode's seed is derived from the root seed and the episode's index (numpy
``SeedSequence(seed, spawn_key=(index,))``), and models are rebuilt from the database
on resume in episode order, so a resumed run gives exactly what an uninterrupted run
gives. Each finished episode is committed atomically; an episode interrupted midway is
redone from its start.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tddp.core import layout
from tddp.core.database import Database
from tddp.core.errors import DatabaseError, EpisodeFailure, PluginFault, TddpError
from tddp.core.faults import blamed
from tddp.core.task import Task
from tddp.reporting import EpisodeCallback, EpisodeProgress, mode_of

log = logging.getLogger("tddp.learn")

#: Failed episodes in a row after which a run stops (a plugin that always fails).
MAX_FAILURES = 10


@dataclass
class EpisodeResult:
    index: int
    seed: int
    status: str
    total_reward: float | None
    reason: str | None = None
    seconds: float = 0.0
    plan_seconds: float = 0.0


@dataclass
class Result:
    """What [`learn`][tddp.learn] did: one `EpisodeResult` per episode index run now."""

    episodes: list[EpisodeResult] = field(default_factory=list)
    skipped: int = 0  # already in the database
    database: str = ""

    @property
    def rewards(self) -> list[float]:
        return [e.total_reward for e in self.episodes if e.total_reward is not None]

    @property
    def note(self) -> str:
        """What a run that ran nothing did instead ("" when it ran episodes)."""
        if self.episodes or not self.skipped:
            return ""
        return (
            f"nothing to run: {self.database} already holds episodes 1-{self.skipped}; "
            "ask for more episodes to continue it"
        )

    def __repr__(self) -> str:
        failed = sum(e.status == "failed" for e in self.episodes)
        text = (
            f"Result(episodes=<{len(self.episodes)} run, {failed} failed>, "
            f"skipped={self.skipped}, database={self.database!r}"
        )
        return text + (f", note={self.note!r})" if self.note else ")")


def episode_seeds(seed: int, index: int) -> tuple[int, np.random.SeedSequence]:
    """(environment seed, planner seed sequence) of episode ``index`` of a run."""
    sequence = np.random.SeedSequence(seed, spawn_key=(index,))
    env_seed = int(sequence.generate_state(1, dtype=np.uint32)[0])
    return env_seed, sequence.spawn(1)[0]


def open_database(
    task: Task, database: Database | str | Path, reuse: bool = False, must_exist: bool = False
) -> Database:
    if isinstance(database, Database):
        return database
    path = Path(database)
    if must_exist and not path.exists():
        raise TddpError(f"{path}: no such database")
    if not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    return Database(path, task_name=task.name, task_hash=task.hash, reuse=reuse)


def warm_start(task: Task, database: Database) -> int:
    """Add every process sample of ``database`` to the task's learned models; returns count."""
    added = 0
    for process in task.graph.processes:
        if not process.model.learned:
            continue
        inputs, outputs = database.samples(
            list(process.inputs), process.output, list(process.action_slices)
        )
        if len(inputs) == 0:
            continue
        ctx = process.context
        if inputs.shape[1] != ctx.input_dim or outputs.shape[1] != ctx.output_dim:
            raise TddpError(
                f"{database.path}: samples of process {ctx.name} have {inputs.shape[1]} inputs "
                f"and {outputs.shape[1]} outputs; this task expects {ctx.input_dim} and "
                f"{ctx.output_dim}"
            )
        with blamed("model", process.model, f"process {ctx.name} (warm start)"):
            process.model.update(inputs, outputs)
        added += len(inputs)
    for name, info in task.graph.branchings.items():
        if info.selection or not getattr(info.model, "learned", False):
            continue
        acting = bool(task.graph.stages[name].action_dim)
        inputs, outputs = database.bifurcation_samples(name, list(info.branches), acting)
        if len(inputs) == 0:
            continue
        if inputs.shape[1] != info.context.input_dim:
            raise TddpError(
                f"{database.path}: samples of the bifurcation at {name!r} have "
                f"{inputs.shape[1]} inputs; this task expects {info.context.input_dim}"
            )
        info.model.update(inputs, outputs)
        added += len(inputs)
    return added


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
        skipped = _not_taken(graph, states, selected)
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
    outcomes = _bifurcation_outcomes(graph, states, actions, status)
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


def _not_taken(graph, states, selected) -> set[str]:
    """Stages an episode need not observe: those of skills not chosen and of branches
    that did not happen."""
    out: set[str] = set()
    for name, info in graph.branchings.items():
        if name not in states:
            continue
        for branch in info.branches:
            chosen = selected.get(name) == branch if info.selection else branch in states
            if not chosen:
                out |= info.subtrees[branch]
    return out


def _bifurcation_outcomes(graph, states, actions, status: str) -> dict[str, list[str]]:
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


def learn(
    task: Task,
    episodes: int,
    database: Database | str | Path,
    seed: int = 0,
    *,
    reuse: bool = False,
    warm: list[Database | str | Path] | None = None,
    planner=None,
    progress: bool | None = None,
    callback: Callable[[EpisodeResult], None] | None = None,
    max_failures: int | None = MAX_FAILURES,
) -> Result:
    """Run episodes ``0 .. episodes-1`` of a run, skipping those already in ``database``.

    Args:
        warm: databases whose samples train the models before this run's own (the
            paper's Fig. 7 plans with models learned beforehand).
        progress: ``True`` a rich progress bar, ``False`` nothing, ``None`` (default) the
            bar when stderr is a terminal and plain log lines otherwise.
        max_failures: failed episodes in a row after which the run stops with a
            [`TddpError`][tddp.TddpError] (see `run_episodes`); ``None`` never stops.
    """
    if episodes < 0:
        raise TddpError(f"episodes must be >= 0, got {episodes}")
    db = open_database(task, database, reuse=reuse)
    try:
        for other in warm or []:
            other_db = open_database(task, other, reuse=True, must_exist=True)
            try:
                warm_start(task, other_db)
            finally:
                if other_db is not other:
                    other_db.close()
        return _learn(task, episodes, db, seed, planner, progress, callback, database, max_failures)
    finally:
        if db is not database:  # opened here from a path: closed here
            db.close()


def _learn(task, episodes, db, seed, planner, progress, callback, given, max_failures) -> Result:
    warm_start(task, db)
    finished = db.done_indices()
    _check_seed(db, seed)
    # Lazily: a huge episode count costs nothing before its episodes run.
    skipped = sum(1 for i in finished if 0 <= i < episodes)
    todo = (i for i in range(episodes) if i not in finished)
    result = Result(skipped=skipped, database=str(getattr(db, "path", given)))
    if skipped == episodes:
        log.warning(result.note)
        return result
    planner = planner or task.planner()
    carried = db.latest_state("planner")
    if carried is not None and hasattr(planner, "restore"):
        with blamed("planner", planner, f"restore from {db.path}"):
            planner.restore(carried)
    recent = [row.total_reward for row in db.episodes("done")]
    bar = EpisodeProgress(episodes, result.skipped, mode_of(progress), recent)
    hooks: list[EpisodeCallback] = [bar]
    if callback is not None:
        hooks.append(_FunctionCallback(callback))
    with bar:
        result.episodes = run_episodes(
            task, todo, seed, db, planner=planner, callbacks=hooks, max_failures=max_failures
        )
    return result


def _check_seed(db: Database, seed: int) -> None:
    """Refuse to resume a run with another root seed than the one it was started with.

    Each episode's environment seed derives from the root seed and its index
    (`episode_seeds`), so the stored seeds tell which root seed a run used.
    """
    for row in db.episodes():
        if row.index < 0:  # no run writes one; SeedSequence would refuse it with a traceback
            raise DatabaseError(
                f"{db.path}: episode index {row.index} is negative; the database is damaged"
            )
        if row.seed != episode_seeds(seed, row.index)[0]:
            raise TddpError(
                f"{db.path}: episode {row.index + 1} was run with another root seed than "
                f"--seed {seed}; resume with the seed the run was started with, or give "
                "another database (or delete this one) to start afresh"
            )


@dataclass
class _FunctionCallback:
    function: Callable[[EpisodeResult], None]

    def on_episode(self, outcome: EpisodeResult) -> None:
        self.function(outcome)


def run_episodes(
    task: Task,
    indices: Iterable[int],
    seed: int,
    record: Database,
    *,
    planner=None,
    models: Database | None = None,
    stored_index: Callable[[int], int] | None = None,
    update: bool = True,
    callbacks: Sequence[EpisodeCallback] = (),
    max_failures: int | None = MAX_FAILURES,
) -> list[EpisodeResult]:
    """The episode runner: episodes ``indices`` of a run, each begun, run and recorded.

    The one loop behind [`learn`][tddp.learn] and an experiment's test episodes. One environment
    serves every episode and is closed at the end.

    Args:
        task: the task (its environment and, by default, its planner).
        indices: episode indices; each gives the episode's seeds (`episode_seeds`).
        seed: the run's root seed.
        record: the database each episode is written to.
        planner: the planner plugin (default the task's own).
        models: the database the planner reads (default ``record``).
        stored_index: the index an episode is recorded under (default its own index).
        update: whether the learned models learn from each episode.
        callbacks: objects whose ``on_episode(outcome)`` is called after every episode.
        max_failures: after this many failed episodes in a row the run stops with a
            [`TddpError`][tddp.TddpError] naming the last reason (every episode so far is
            recorded; a resumed run redoes none of them); ``None`` never stops.

    Returns:
        One `EpisodeResult` per index, in order.
    """
    if max_failures is not None and max_failures < 1:
        raise TddpError(f"max_failures must be >= 1 or None, got {max_failures}")
    planner = planner or task.planner()
    env = task.environment()
    outcomes = []
    streak = 0
    try:
        for index in indices:
            stored = index if stored_index is None else stored_index(index)
            episode_id = record.begin_episode(stored, episode_seeds(seed, index)[0])
            outcome = run_episode(
                task,
                env,
                record if models is None else models,
                index,
                seed,
                planner,
                episode_id,
                update=update,
                record=record,
            )
            outcomes.append(outcome)
            for callback in callbacks:
                callback.on_episode(outcome)
            streak = streak + 1 if outcome.status == "failed" else 0
            if max_failures is not None and streak >= max_failures:
                raise TddpError(
                    f"stopped after {streak} failed episodes in a row (the limit, max_failures="
                    f"{max_failures}); the last, episode {outcome.index}: {outcome.reason}"
                )
    finally:
        env.close()
    return outcomes
