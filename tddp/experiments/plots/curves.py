"""Fig. 8 / 9: learning curves of an on-line experiment.

Below the axes, a legend names each condition with what it changes (the experiment
file's overrides and the comment on its line, recorded in experiment.json as the
condition's ``description``). Dashed lines mark the reward levels the task declares: the
reward reachable in practice (``reward_reference.reachable``) and the best possible one
(``best_reward``), where every condition's task agrees on them.
"""

from __future__ import annotations

import textwrap

import matplotlib.pyplot as plt
import numpy as np

from tddp.experiments.plots.results import conditions_of
from tddp.experiments.summary import best_reward, reachable_reward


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
    for condition in conditions_of(experiment, results):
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
    described = {c["name"]: c.get("description") or "" for c in experiment["conditions"]}
    figure, axis = plt.subplots(figsize=(7.5, 4.8 + 0.25 * len(curves)), layout="constrained")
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
            label=_label(condition, int(curve["trials"]), described.get(condition, "")),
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
    _reward_levels(axis, results)
    axis.set_xlabel("episode")
    axis.set_ylabel(f"total reward (moving average over {window} episodes)")
    axis.set_title(f"{experiment['name']}: mean over trials ± one standard error")
    axis.grid(alpha=0.3)
    figure.legend(loc="outside lower left", fontsize="small")
    return figure


def _label(condition: str, trials: int, description: str) -> str:
    """A condition's legend entry: its name, trials and what it changes, wrapped."""
    text = f"{condition} ({trials} trials)" + (f": {description}" if description else "")
    return "\n    ".join(textwrap.wrap(text, 95, break_on_hyphens=False))


def _reward_levels(axis, results) -> None:
    """Dashed lines at the reachable and the best possible reward, where declared."""
    reachable, best = reachable_reward(results), best_reward(results)
    if reachable is not None:
        label = f"reachable reward {reachable:g} (the task's reward_reference)"
        axis.axhline(reachable, color="0.25", linestyle="--", linewidth=1, label=label)
    if best is not None and best != reachable:
        label = f"best possible reward {best:g} (the task's best_reward)"
        axis.axhline(best, color="0.55", linestyle=(0, (1, 2)), linewidth=1, label=label)
