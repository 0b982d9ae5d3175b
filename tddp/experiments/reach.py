"""Sample efficiency of on-line trials: the episodes each needs to reach a reward level.

A trial *reaches* ``level`` at episode e (1-based) when the mean reward of its episodes
e − window + 1 … e is at least ``level`` for the first time; a trailing mean rather than
one episode, so a single lucky episode does not count as learned. Episodes that failed to
run (no reward) are left out of the mean, as in comparison.csv; a window with no reward
does not reach. A trial that never reaches it within its N episodes is *censored*: it
needed more than N.

Per condition, `reach_rows` gives the share of trials that reached the level (with its
95 % Wilson interval) and the median number of episodes, the censored trials counted as
N + 1 (so the median is a lower bound when it is N + 1, written ``> N``). Against a
baseline, trials are paired by number: the paired difference of episodes needed (censored
as N + 1, so the difference is conservative for a condition that reaches late or not at
all) with a bootstrap 95 % interval, and how often each reached first.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tddp.core.errors import TddpError
from tddp.experiments.revisions import check_revisions
from tddp.experiments.statistics import paired_difference, wilson


def episodes_to_reach(
    rewards: Sequence[float | None], level: float, window: int = 10
) -> int | None:
    """The first episode (1-based) whose trailing ``window``-episode mean reward is at least
    ``level``; None if no episode's is. ``None`` rewards (episodes that failed to run) are
    left out of the means. Windows shorter than ``window`` (the first episodes) do not count.

    Raises:
        TddpError: ``window`` below 1 or ``level`` not finite.
    """
    if window < 1:
        raise TddpError(f"reach window must be at least 1 episode, got {window}")
    if not math.isfinite(level):
        raise TddpError(f"reach level must be a finite reward, got {level}")
    values = np.array([np.nan if r is None else float(r) for r in rewards], dtype=float)
    for end in range(window, values.size + 1):
        recent = values[end - window : end]
        recent = recent[np.isfinite(recent)]
        if recent.size and recent.mean() >= level:
            return end
    return None


def reach_rows(
    results: list[Mapping[str, Any]],
    level: float,
    window: int = 10,
    baseline: str | None = None,
    allow_mixed: bool = False,
) -> list[dict[str, Any]]:
    """Per condition of on-line trial ``results``: how many trials reach ``level`` and after
    how many episodes, and the paired comparison with ``baseline`` (default the first
    condition). See the module's docstring for the definitions.

    Raises:
        TddpError: an off-line trial, trials of several revisions (unless ``allow_mixed``),
            or conditions whose trials have different numbers of episodes.
    """
    check_revisions(results, allow_mixed)
    needed: dict[str, dict[int, int | None]] = {}
    lengths: dict[str, set[int]] = {}
    for result in results:
        if result["kind"] != "online":
            raise TddpError(
                f"{result.get('condition')!r} trial {result.get('trial')}: episodes to "
                "reach a level are counted for on-line trials only"
            )
        rewards = [e.get("reward") for e in result["episodes"]]
        condition = result["condition"]
        needed.setdefault(condition, {})[int(result["trial"])] = episodes_to_reach(
            rewards, level, window
        )
        lengths.setdefault(condition, set()).add(len(rewards))
    if not needed:
        return []
    counts = {n for lens in lengths.values() for n in lens}
    if len(counts) > 1:
        raise TddpError(
            "episodes to reach a level compare trials of equal length; these have "
            + ", ".join(f"{c}: {sorted(n)}" for c, n in lengths.items())
            + " episodes"
        )
    (episodes,) = counts
    censored = episodes + 1
    baseline = next(iter(needed)) if baseline is None else baseline
    base = needed.get(baseline, {})
    rows = []
    for condition, trials in needed.items():
        reached = sum(v is not None for v in trials.values())
        low, high = wilson(reached, len(trials))
        as_counted = [censored if v is None else v for v in trials.values()]
        row = {
            "condition": condition,
            "trials": len(trials),
            "episodes": episodes,
            "reached": reached,
            "reached_low": low,
            "reached_high": high,
            "median_episodes": float(np.median(as_counted)),
            "baseline": "",
        }
        common = sorted(set(base) & set(trials))
        if condition != baseline and common:
            mine = [censored if trials[t] is None else trials[t] for t in common]
            theirs = [censored if base[t] is None else base[t] for t in common]
            diff = paired_difference(mine, theirs)
            row.update(
                diff.columns(),
                baseline=baseline,
                earlier=diff.losses,  # fewer episodes than the baseline's trial
                later=diff.wins,
            )
        rows.append(row)
    return rows


def median_text(row: Mapping[str, Any]) -> str:
    """A reach row's median episodes, ``> N`` when censored (more than half never reached)."""
    median = row["median_episodes"]
    if median > row["episodes"]:
        return f"> {row['episodes']}"
    return f"{median:g}"
