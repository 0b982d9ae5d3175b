"""Fig. 10's data: J estimated over two dimensions of a stage, from a trial's database."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tddp.core import registry
from tddp.core.database import Database
from tddp.core.errors import TddpError
from tddp.core.learning import warm_start
from tddp.core.task import load_task
from tddp.experiments.conditions import dimension
from tddp.experiments.trials import RESULT


def surface_database(directory: Path, result: Mapping[str, Any]) -> Path:
    trial = directory / "trials"
    for condition in trial.iterdir():
        candidate = condition / str(result["trial"]) / RESULT
        if (
            candidate.is_file()
            and json.loads(candidate.read_text())["condition"] == result["condition"]
        ):
            if result["kind"] == "online":
                return candidate.parent / result["database"]
            first = next(iter(result["model_sets"].values()))
            return directory / first["database"]
    raise TddpError(f"no database of {result['condition']} trial {result['trial']}")


def task_of(result: Mapping[str, Any]):
    """A trial's task, after importing the plugin modules the trial imported."""
    configuration = result["configuration"]
    recorded = [p for p in configuration.get("plugins") or [] if Path(p).exists() or "/" not in p]
    registry.load_modules(recorded)
    try:
        return load_task(configuration["task"])
    except TddpError as error:
        where = configuration.get("task_file") or "the trial's task"
        raise TddpError(
            f"{where} (condition {result['condition']!r}): "
            + str(error).replace("<task>:", "line ")
        ) from None


def estimate_surface(
    result: Mapping[str, Any], database: Path, stage: str, x: str, y: str, grid: int = 25
) -> dict[str, Any]:
    """J from ``stage`` on a ``grid`` × ``grid`` mesh of dimensions ``x`` and ``y``.

    The models are rebuilt from ``database``; every other dimension (of the stage's state,
    its action, later actions and the other stages already observed) is held at the median
    of the database's samples. Returns ``x``, ``y`` (grid,), ``value`` (grid, grid) with
    ``value[j, i]`` at ``(x[i], y[j])``, and the samples' ``points`` (M, 2).
    """
    task = task_of(result)
    observations = _observations(task, database)
    picked = [dimension(task, stage, x), dimension(task, stage, y)]
    samples = _Samples.of(task, observations, stage, database)
    axes_values = [_axis_values(task, stage, samples.states, grid, *p) for p in picked]
    value = _evaluate_grid(task, stage, picked, axes_values, samples)
    fixed = _held_inputs(task, stage, picked, samples)
    return {
        "x": axes_values[0],
        "y": axes_values[1],
        "value": value,
        "points": _sample_points(stage, picked, samples),
        "fixed": fixed,  # every other input, held at the median of the samples
        "labels": [axis_label(task, stage, kind, index) for kind, index in picked],
        "units": {name: unit_of(task, *name.split(".", 1)) for name in fixed},
    }


@dataclass
class _Samples:
    """What a trial's database observed, as the surface needs it: the episodes that
    observed ``stage`` (``seen``), their states there (M, dim) and the medians of the
    stage's state, of the actions of the stage's problem and of earlier stages' states."""

    seen: list
    states: np.ndarray
    base_state: np.ndarray
    base_actions: dict[str, np.ndarray]
    observed: dict[str, np.ndarray]

    @classmethod
    def of(cls, task, observations: list, stage: str, database: Path) -> _Samples:
        """The samples of ``observations`` (one mapping per episode of ``database``)."""
        graph = task.graph
        seen = [o for o in observations if stage in o]
        if not seen:
            raise TddpError(f"{database}: no episode observed stage {stage!r}")
        states = np.array([o[stage].state for o in seen])
        actions = {
            s: np.array([o[s].action for o in observations if s in o and o[s].action is not None])
            for s in graph.action_stages(stage)
        }
        later = set(graph.descendants(stage)) | {stage}
        ancestors = [s for s in graph.order[: list(graph.order).index(stage)] if s not in later]
        observed = {
            s: np.median(np.array([o[s].state for o in observations if s in o]), axis=0)
            for s in ancestors
            if any(s in o for o in observations)
        }
        base_actions = {s: np.median(a, axis=0) for s, a in actions.items() if len(a)}
        return cls(seen, states, np.median(states, axis=0), base_actions, observed)


def _observations(task, database: Path) -> list:
    """Every done episode's observations of ``database``, its models warm-started into
    ``task``."""
    with Database(database, readonly=True) as db:
        if warm_start(task, db) == 0:
            raise TddpError(f"{database}: no samples to learn the models from")
        return [db.observations(row.id) for row in db.episodes("done")]


def _axis_values(task, stage: str, states, grid: int, kind: str, index: int) -> np.ndarray:
    """``grid`` values across a dimension: an action's bounds, a state's declared bounds
    or, where they are not finite, the range of the samples."""
    info = task.graph.stages[stage]
    if kind == "action":
        low, high = info.action_bounds[index]
    else:
        bounds = info.context.state_bounds[index]
        low, high = (
            (bounds[0], bounds[1])
            if np.all(np.isfinite(bounds))
            else (states[:, index].min(), states[:, index].max())
        )
        if high <= low:
            low, high = low - 0.5, high + 0.5
    return np.linspace(low, high, grid)


def _evaluate_grid(task, stage: str, picked, axes_values, samples: _Samples) -> np.ndarray:
    """J at every point of the mesh (grid, grid): one belief per distinct state, every
    action variation of it in one batch."""
    grid = len(axes_values[0])
    value = np.full((grid, grid), np.nan)
    mesh_x, mesh_y = np.meshgrid(*axes_values)  # (grid, grid): [j, i] = (x_i, y_j)
    points = list(zip(mesh_x.ravel(), mesh_y.ravel(), strict=True))
    state_axes = [k for k, (kind, _) in enumerate(picked) if kind == "state"]
    groups: dict[tuple, list[int]] = {}
    for n, point in enumerate(points):
        groups.setdefault(tuple(point[k] for k in state_axes), []).append(n)
    for key, members in groups.items():
        state = samples.base_state.copy()
        for k, v in zip(state_axes, key, strict=True):
            state[picked[k][1]] = v
        problem = task.problem(stage, task.belief(stage, state, samples.observed))
        flat = (
            np.tile(problem.join(samples.base_actions), (len(members), 1)) if problem.dim else None
        )
        if flat is None:
            flat = np.zeros((len(members), 0))
        for k, (kind, index) in enumerate(picked):
            if kind == "action":
                column = problem.slices[stage].start + index
                flat[:, column] = [points[n][k] for n in members]
        values = problem.evaluate(flat, gradient=False).value
        value.ravel()[members] = values
    return value


def _sample_points(stage: str, picked, samples: _Samples) -> np.ndarray:
    """The samples' coordinates on the two picked dimensions (M, 2)."""
    return np.column_stack(
        [
            samples.states[:, index]
            if kind == "state"
            else np.array(
                [o[stage].action[index] for o in samples.seen if o[stage].action is not None]
            )
            for kind, index in picked
        ]
    )


def _held_inputs(task, stage: str, picked, samples: _Samples) -> dict[str, float]:
    """Every input other than the two picked, ``stage.name`` -> the samples' median."""
    graph = task.graph
    info = graph.stages[stage]
    fixed = {
        f"{stage}.{name}": float(samples.base_state[k])
        for k, name in enumerate(info.context.state_names)
        if ("state", k) not in picked
    }
    for s, vector in samples.base_actions.items():
        names = graph.stages[s].action_names
        fixed.update(
            {
                f"{s}.{n}": float(vector[k])
                for k, n in enumerate(names)
                if (s != stage or ("action", k) not in picked)
            }
        )
    for s, vector in samples.observed.items():
        names = graph.stages[s].context.state_names
        fixed.update({f"{s}.{n}": float(v) for n, v in zip(names, vector, strict=True)})
    return fixed


def unit_of(task, stage: str, name: str) -> str:
    """The unit a task file declares for a dimension of a stage (``units:``), or ""."""
    spec = task.spec.stages.get(stage)
    return spec.units.get(name, "") if spec is not None else ""


def axis_label(task, stage: str, kind: str, index: int) -> str:
    """``x1 state rcv_x [m]``: a surface axis, with its unit where the task declares one."""
    info = task.graph.stages[stage]
    name = info.action_names[index] if kind == "action" else info.context.state_names[index]
    unit = unit_of(task, stage, name)
    return f"{stage} {kind} {name}" + (f" [{unit}]" if unit else "")


def default_surface(task) -> dict[str, str] | None:
    graph = task.graph
    for stage in reversed(graph.order):
        info = graph.stages[stage]
        if info.action_dim and info.dim:
            return {
                "stage": stage,
                "x": f"state:{info.context.state_names[0]}",
                "y": f"action:{info.action_names[0]}",
            }
    return None
