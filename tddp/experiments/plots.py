"""Figures of a results folder (PNG and SVG), in the style of the paper's Fig. 7–10.

* ``bars`` (off-line experiments, Fig. 7): per condition and model set, the mean, min and
  max over all test episodes of (a) the reward and (b) the planning time per episode.
* ``curves`` (on-line, Fig. 8/9): each trial's rewards smoothed by a trailing moving
  average (10 episodes), then the mean over trials and a band of ± one standard error.
* ``surface`` (Fig. 10): J estimated from one stage over two of its dimensions (state or
  action), with the models rebuilt from a trial's database; every other dimension at the
  median of the database's samples.
"""

from __future__ import annotations

import json
import textwrap
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tddp.core import registry  # noqa: E402
from tddp.core.database import Database  # noqa: E402
from tddp.core.errors import TddpError  # noqa: E402
from tddp.core.learning import warm_start  # noqa: E402
from tddp.core.task import load_task  # noqa: E402
from tddp.experiments.conditions import dimension  # noqa: E402
from tddp.experiments.schema import folder_name  # noqa: E402
from tddp.experiments.trials import RESULT  # noqa: E402

FORMATS = ("png", "svg")


def load_results(directory: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The resolved experiment and every complete trial's result, in condition order."""
    directory = Path(directory)
    meta = directory / "experiment.json"
    if not meta.is_file():
        raise TddpError(f"{directory}: not a results folder of `tddp experiment` (no {meta.name})")
    experiment = read_json(meta)
    conditions = experiment.get("conditions")
    if not isinstance(conditions, list) or not all(
        isinstance(c, dict) and isinstance(c.get("folder"), str) and "name" in c for c in conditions
    ):
        raise TddpError(
            f"{meta}: malformed (its 'conditions' must be a list of objects with 'name' and "
            "'folder'); rerun `tddp experiment` into this folder to rewrite it"
        )
    results = []
    for condition in conditions:
        folder = directory / "trials" / Path(condition["folder"]).name
        trials = [p for p in folder.glob(f"*/{RESULT}") if p.parent.name.isdigit()]
        for path in sorted(trials, key=lambda p: int(p.parent.name)):
            results.append(read_json(path))
    if not results:
        raise TddpError(f"{directory}: no complete trial yet (no trials/*/*/{RESULT})")
    return experiment, results


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object written by `tddp experiment`, or a TddpError saying why it is not one."""
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as error:
        raise TddpError(
            f"{path}: not readable as the JSON `tddp experiment` writes: {error}"
        ) from None
    if not isinstance(value, dict):
        raise TddpError(f"{path}: malformed (a JSON {type(value).__name__}, not an object)")
    return value


def _conditions(experiment, results) -> list[str]:
    present = {r["condition"] for r in results}
    return [c["name"] for c in experiment["conditions"] if c["name"] in present]


# -- Fig. 7 ------------------------------------------------------------------------------
def bars_figure(experiment, results) -> plt.Figure:
    conditions = _conditions(experiment, results)
    sets = list(experiment["offline"]["model_sets"])
    figure, axes = plt.subplots(2, 1, figsize=(max(6.0, 1.1 * len(conditions) + 2), 7.5))
    width = 0.8 / len(sets)
    for row, (what, label) in enumerate(
        (("reward", "reward"), ("plan_seconds", "planning time per episode [s]"))
    ):
        axis = axes[row]
        for k, name in enumerate(sets):
            means, lows, highs = [], [], []
            for condition in conditions:
                values = [
                    e[what]
                    for r in results
                    if r["condition"] == condition
                    for e in r["model_sets"][name]["episodes"]
                    if e[what] is not None
                ]
                values = values or [np.nan]
                means.append(np.mean(values))
                lows.append(np.min(values))
                highs.append(np.max(values))
            where = np.arange(len(conditions)) + (k - (len(sets) - 1) / 2) * width
            means, lows, highs = map(np.asarray, (means, lows, highs))
            axis.bar(where, means, width, label=name, alpha=0.85)
            axis.errorbar(
                where,
                means,
                yerr=[means - lows, highs - means],
                fmt="none",
                ecolor="black",
                capsize=3,
                linewidth=1,
            )
        axis.set_xticks(np.arange(len(conditions)), conditions, rotation=30, ha="right")
        axis.set_xlabel("condition")
        axis.set_ylabel(label)
        axis.grid(axis="y", alpha=0.3)
        axis.legend(fontsize="small")
    trials = max(r["trial"] for r in results) + 1
    axes[0].set_title(f"(a) reward — mean, min and max over {trials} trials")
    axes[1].set_title("(b) planning time — mean, min and max")
    figure.suptitle(experiment["name"])
    figure.tight_layout()
    return figure


# -- Fig. 8 / 9 --------------------------------------------------------------------------
def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` values, ignoring NaN (failed episodes)."""
    values = np.asarray(values, float)
    out = np.full(values.shape, np.nan)
    for i in range(values.size):
        part = values[max(0, i - window + 1) : i + 1]
        part = part[np.isfinite(part)]
        if part.size:
            out[i] = part.mean()
    return out


def learning_curves(experiment, results, window: int = 10) -> dict[str, dict[str, np.ndarray]]:
    """Per condition: ``episode``, ``mean``, ``stderr`` and ``trials`` of the smoothed rewards."""
    out = {}
    for condition in _conditions(experiment, results):
        runs = []
        for result in results:
            if result["condition"] != condition:
                continue
            rewards = np.full(max(e["index"] for e in result["episodes"]) + 1, np.nan)
            for e in result["episodes"]:
                if e["reward"] is not None:
                    rewards[e["index"]] = e["reward"]
            runs.append(moving_average(rewards, window))
        length = min(len(r) for r in runs)
        stack = np.vstack([r[:length] for r in runs])
        count = np.sum(np.isfinite(stack), axis=0)
        mean = np.nanmean(stack, axis=0) if stack.size else stack
        spread = (
            np.nanstd(stack, axis=0, ddof=1) / np.sqrt(count) if len(runs) > 1 else np.zeros(length)
        )
        out[condition] = {
            "episode": np.arange(1, length + 1),
            "mean": mean,
            "stderr": spread,
            "trials": np.array(len(runs)),
            "runs": stack,  # (trials, episodes): each trial's smoothed rewards
        }
    return out


#: Line styles and markers cycled with the colours, so that overlapping curves stay apart.
_STYLES = [("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"), ((0, (5, 1, 1, 1)), "v")]


def curves_figure(
    experiment, results, window: int = 10, per_trial: bool | None = None
) -> plt.Figure:
    """Mean learning curve ± SE per condition; ``per_trial`` adds every trial's curve.

    The first ``window - 1`` episodes average fewer episodes than the window; they are
    shaded. ``per_trial`` defaults to the experiment's ``plots.per_trial``.
    """
    if per_trial is None:
        per_trial = bool(experiment.get("plots", {}).get("per_trial", False))
    curves = learning_curves(experiment, results, window)
    figure, axis = plt.subplots(figsize=(7.5, 4.8))
    for number, (condition, curve) in enumerate(curves.items()):
        style, marker = _STYLES[number % len(_STYLES)]
        every = max(len(curves), len(curve["episode"]) // 8)  # distinct marker offsets
        (line,) = axis.plot(
            curve["episode"],
            curve["mean"],
            linestyle=style,
            marker=marker,
            markevery=(number % every, every),
            markersize=4,
            label=f"{condition} ({int(curve['trials'])} trials)",
        )
        if per_trial:
            for run in curve["runs"]:
                axis.plot(curve["episode"], run, color=line.get_color(), alpha=0.3, lw=0.7)
        axis.fill_between(
            curve["episode"],
            curve["mean"] - curve["stderr"],
            curve["mean"] + curve["stderr"],
            color=line.get_color(),
            alpha=0.2,
            linewidth=0,
        )
    if window > 1:
        axis.axvspan(
            0.5, min(window - 0.5, len(next(iter(curves.values()))["episode"]) + 0.5),
            color="0.85", alpha=0.5, lw=0,
            label=f"episodes 1-{window - 1}: averaged over fewer than {window}",
        )  # fmt: skip
    axis.set_xlabel("episode")
    axis.set_ylabel(f"total reward (moving average over {window} episodes)")
    axis.set_title(f"{experiment['name']}: mean over trials ± one standard error")
    axis.grid(alpha=0.3)
    axis.legend(fontsize="small")
    figure.tight_layout()
    return figure


# -- Fig. 10 -----------------------------------------------------------------------------
def _surface_database(directory: Path, result: Mapping[str, Any]) -> Path:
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


def _task_of(result: Mapping[str, Any]):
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
    task = _task_of(result)
    with Database(database, readonly=True) as db:
        if warm_start(task, db) == 0:
            raise TddpError(f"{database}: no samples to learn the models from")
        observations = [db.observations(row.id) for row in db.episodes("done")]
    graph = task.graph
    picked = [dimension(task, stage, x), dimension(task, stage, y)]
    seen = [o for o in observations if stage in o]
    if not seen:
        raise TddpError(f"{database}: no episode observed stage {stage!r}")
    states = np.array([o[stage].state for o in seen])
    problem_stages = graph.action_stages(stage)
    actions = {
        s: np.array([o[s].action for o in observations if s in o and o[s].action is not None])
        for s in problem_stages
    }
    later = set(graph.descendants(stage)) | {stage}
    ancestors = [s for s in graph.order[: list(graph.order).index(stage)] if s not in later]
    observed = {
        s: np.median(np.array([o[s].state for o in observations if s in o]), axis=0)
        for s in ancestors
        if any(s in o for o in observations)
    }
    base_state = np.median(states, axis=0)
    base_actions = {s: np.median(a, axis=0) for s, a in actions.items() if len(a)}
    info = graph.stages[stage]

    def axis_values(kind: str, index: int) -> np.ndarray:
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

    axes_values = [axis_values(*p) for p in picked]
    value = np.full((grid, grid), np.nan)
    mesh_x, mesh_y = np.meshgrid(*axes_values)  # (grid, grid): [j, i] = (x_i, y_j)
    points = list(zip(mesh_x.ravel(), mesh_y.ravel(), strict=True))
    state_axes = [k for k, (kind, _) in enumerate(picked) if kind == "state"]
    # One belief per distinct state; every action variation in one batch.
    groups: dict[tuple, list[int]] = {}
    for n, point in enumerate(points):
        groups.setdefault(tuple(point[k] for k in state_axes), []).append(n)
    for key, members in groups.items():
        state = base_state.copy()
        for k, v in zip(state_axes, key, strict=True):
            state[picked[k][1]] = v
        problem = task.problem(stage, task.belief(stage, state, observed))
        flat = np.tile(problem.join(base_actions), (len(members), 1)) if problem.dim else None
        if flat is None:
            flat = np.zeros((len(members), 0))
        for k, (kind, index) in enumerate(picked):
            if kind == "action":
                column = problem.slices[stage].start + index
                flat[:, column] = [points[n][k] for n in members]
        values = problem.evaluate(flat, gradient=False).value
        value.ravel()[members] = values
    sample_points = np.column_stack(
        [
            states[:, index]
            if kind == "state"
            else np.array([o[stage].action[index] for o in seen if o[stage].action is not None])
            for kind, index in picked
        ]
    )
    fixed = {
        f"{stage}.{name}": float(base_state[k])
        for k, name in enumerate(info.context.state_names)
        if ("state", k) not in picked
    }
    for s, vector in base_actions.items():
        names = graph.stages[s].action_names
        fixed.update(
            {
                f"{s}.{n}": float(vector[k])
                for k, n in enumerate(names)
                if (s != stage or ("action", k) not in picked)
            }
        )
    for s, vector in observed.items():
        names = graph.stages[s].context.state_names
        fixed.update({f"{s}.{n}": float(v) for n, v in zip(names, vector, strict=True)})
    return {
        "x": axes_values[0],
        "y": axes_values[1],
        "value": value,
        "points": sample_points,
        "fixed": fixed,  # every other input, held at the median of the samples
    }


def _default_surface(task) -> dict[str, str] | None:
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


def surface_figure(directory, experiment, results, surface=None) -> plt.Figure | None:
    spec = dict(experiment.get("plots", {}).get("surface") or {})
    spec.update(surface or {})
    conditions = spec.get("conditions") or _conditions(experiment, results)
    trial = spec.get("trial", 0)
    chosen = [r for c in conditions for r in results if r["condition"] == c and r["trial"] == trial]
    if not chosen:
        chosen = [
            next(r for r in results if r["condition"] == c)
            for c in conditions
            if any(r["condition"] == c for r in results)
        ]
    if not chosen:
        return None
    if "stage" not in spec or "x" not in spec or "y" not in spec:
        default = _default_surface(_task_of(chosen[0]))
        if default is None:
            return None
        spec = {**default, **spec}
    estimates = []
    for result in chosen:
        try:
            database = _surface_database(Path(directory), result)
            data = estimate_surface(
                result, database, spec["stage"], spec["x"], spec["y"], spec.get("grid", 25)
            )
        except TddpError as error:  # e.g. too few episodes for a learned model to predict
            warnings.warn(
                f"surface of {result['condition']} (trial {result['trial']}) not drawn: {error}",
                stacklevel=2,
            )
            continue
        estimates.append((result, data))
    if not estimates:
        return None
    finite = np.concatenate([d["value"][np.isfinite(d["value"])] for _, d in estimates])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if high <= low:
        low, high = low - 0.5, high + 0.5
    levels = np.linspace(low, high, 21)  # one colour scale across the panels
    # The other inputs are held at each trial's sample medians: once above the panels
    # when they agree (to 3 digits), else above each panel.
    same = len({_held(d["fixed"], 10_000) for _, d in estimates}) == 1
    columns = 1 if len(estimates) == 1 else 2
    rows = -(-len(estimates) // columns)
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(5.0 * columns + 1.2, 4.2 * rows + 1.4),
        squeeze=False,
        layout="constrained",
    )
    for axis, (result, data) in zip(axes.ravel(), estimates, strict=False):
        mesh = axis.contourf(
            data["x"], data["y"], data["value"], levels=levels, cmap="viridis", extend="neither"
        )
        axis.scatter(
            data["points"][:, 0], data["points"][:, 1], s=6, c="white", edgecolors="black",
            linewidths=0.3, label="observed samples (the trial's episodes)",
        )  # fmt: skip
        axis.set_xlabel(spec["x"].replace(":", " "))
        axis.set_ylabel(spec["y"].replace(":", " "))
        axis.set_xlim(data["x"][0], data["x"][-1])
        axis.set_ylim(data["y"][0], data["y"][-1])
        axis.set_title(f"{result['condition']} (trial {result['trial']})", fontsize="medium")
        if not same:
            axis.set_title(_held(data["fixed"], 60), fontsize="x-small", loc="left", pad=18)
    for axis in axes.ravel()[len(estimates) :]:
        axis.remove()
    figure.legend(
        *axes.ravel()[0].get_legend_handles_labels(), loc="outside lower left", fontsize="small"
    )
    panels = axes.ravel()[: len(estimates)].tolist()
    figure.colorbar(mesh, ax=panels, label=f"estimated J at {spec['stage']}")
    title = f"{experiment['name']}: estimated J at {spec['stage']} (axes in the task's units)"
    if same:
        title += "\n" + _held(estimates[0][1]["fixed"], 110)
    figure.suptitle(title, fontsize="medium")
    return figure


def _held(fixed: Mapping[str, float], width: int) -> str:
    """The held-fixed inputs as wrapped text: ``held at the samples' medians: a = 1, ...``."""
    if not fixed:
        return "nothing else held fixed"
    text = "held at the samples' medians: " + ", ".join(f"{k} = {v:.3g}" for k, v in fixed.items())
    return "\n".join(textwrap.wrap(text, width))


# -- everything --------------------------------------------------------------------------
def draw(directory, surface: Mapping[str, Any] | None = None) -> dict[str, plt.Figure]:
    """Every figure of a results folder, by name (``bars``, ``curves``, ``surface``)."""
    experiment, results = load_results(directory)
    window = experiment.get("plots", {}).get("window", 10)
    figures = {}
    if experiment["kind"] == "offline":
        figures["bars"] = bars_figure(experiment, results)
    else:
        figures["curves"] = curves_figure(experiment, results, window)
    figure = surface_figure(directory, experiment, results, surface)
    if figure is not None:
        figures["surface"] = figure
    return figures


def plot_results(
    directory: str | Path, out: str | Path | None = None, surface: Mapping[str, Any] | None = None
) -> list[Path]:
    """Draw every figure into ``out`` (default ``DIR/figures``) as PNG and SVG; the paths."""
    directory = Path(directory)
    out = Path(out) if out is not None else directory / "figures"
    out.mkdir(parents=True, exist_ok=True)
    experiment = (
        read_json(directory / "experiment.json")
        if (directory / "experiment.json").is_file()
        else {"name": directory.name}
    )
    written = []
    for name, figure in draw(directory, surface).items():
        for suffix in FORMATS:
            path = out / f"{folder_name(str(experiment['name']), 'experiment')}-{name}.{suffix}"
            figure.savefig(path, dpi=120)
            written.append(path)
        plt.close(figure)
    return written
