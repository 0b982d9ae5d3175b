"""An experiment's comparison.csv: every condition over its trials, and against a baseline.

One row per condition (and model set, off-line): the per-trial score's mean ± SE over
the trials, the failure rate (episodes with total reward < 0) with its 95 % Wilson
interval, and the paired difference from the baseline condition (the first one of the
file) over the trials both have, with a bootstrap 95 % interval and win counts.

A trial's score is the mean reward of the episodes it is judged on: off-line, its test
episodes of that model set; on-line, its last 10 episodes (the learned policy). The
failure rate counts the same episodes; episodes that failed to run (no reward) are left
out of both and counted in ``unfinished``.

Every row names the revisions its trials were run at (``revisions``); trials of several
revisions are refused unless ``allow_mixed`` (`tddp.experiments.revisions`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tddp.core.files import atomic_open
from tddp.experiments.revisions import check_revisions, revision_of
from tddp.experiments.statistics import mean_se, paired_difference, wilson
from tddp.reporting import RECENT

COMPARISON_COLUMNS = (
    "condition",
    "model_set",
    "trials",
    "mean_score",
    "se_score",
    "episodes",
    "unfinished",
    "failures",
    "failure_rate",
    "failure_low",
    "failure_high",
    "baseline",
    "paired_trials",
    "difference",
    "difference_low",
    "difference_high",
    "wins",
    "losses",
    "ties",
    "revisions",
)


def judged_episodes(result: Mapping[str, Any]) -> dict[str, list[Mapping[str, Any]]]:
    """The episodes a trial is judged on, per model set (``""`` for an on-line trial)."""
    if result["kind"] == "online":
        return {"": list(result["episodes"])[-RECENT:]}
    return {name: list(s["episodes"]) for name, s in result["model_sets"].items()}


def comparison_rows(
    results: list[Mapping[str, Any]], baseline: str | None = None, allow_mixed: bool = False
) -> list[dict[str, Any]]:
    """The rows of comparison.csv for trial ``results`` (each a trial's result.json).

    Args:
        results: trial results of any conditions, in any order.
        baseline: the condition the others are paired with (default: the first
            condition in ``results``); trials are paired by their trial number.
        allow_mixed: compare trials run at different revisions (refused otherwise,
            with a `TddpError` naming the mix).
    """
    check_revisions(results, allow_mixed)
    revisions: dict[tuple[str, str], dict[str, None]] = {}
    scores: dict[tuple[str, str], dict[int, float]] = {}
    counts: dict[tuple[str, str], list[int]] = {}  # [episodes, unfinished, failures]
    for result in results:
        for model_set, episodes in judged_episodes(result).items():
            key = (result["condition"], model_set)
            revisions.setdefault(key, {})[revision_of(result)] = None
            rewards = [e["reward"] for e in episodes if e.get("reward") is not None]
            tally = counts.setdefault(key, [0, 0, 0])
            tally[0] += len(rewards)
            tally[1] += len(episodes) - len(rewards)
            tally[2] += sum(r < 0 for r in rewards)
            if rewards:
                scores.setdefault(key, {})[int(result["trial"])] = sum(rewards) / len(rewards)
    if not counts:
        return []
    conditions = list(dict.fromkeys(c for c, _ in counts))
    baseline = conditions[0] if baseline is None else baseline
    rows = []
    for key, (episodes, unfinished, failures) in counts.items():
        condition, model_set = key
        trial_scores = scores.get(key, {})
        mean, se = mean_se(list(trial_scores.values())) if trial_scores else (math.nan,) * 2
        low, high = wilson(failures, episodes) if episodes else (math.nan, math.nan)
        row = {
            "condition": condition,
            "model_set": model_set,
            "trials": len(trial_scores),
            "mean_score": mean,
            "se_score": se,
            "episodes": episodes,
            "unfinished": unfinished,
            "failures": failures,
            "failure_rate": failures / episodes if episodes else math.nan,
            "failure_low": low,
            "failure_high": high,
            "baseline": "",
            "revisions": " ".join(revisions[key]),
        }
        base = scores.get((baseline, model_set), {})
        common = sorted(set(base) & set(trial_scores))
        if condition != baseline and common:
            diff = paired_difference([trial_scores[t] for t in common], [base[t] for t in common])
            row.update(
                baseline=baseline,
                paired_trials=diff.count,
                difference=diff.mean,
                difference_low=diff.low,
                difference_high=diff.high,
                wins=diff.wins,
                losses=diff.losses,
                ties=diff.ties,
            )
        rows.append(row)
    return rows


def write_comparison(
    directory: Path,
    results: list[Mapping[str, Any]],
    baseline: str | None = None,
    allow_mixed: bool = False,
) -> Path:
    """Write ``directory``/comparison.csv (see `comparison_rows`) atomically."""
    path = Path(directory) / "comparison.csv"
    rows = comparison_rows(results, baseline, allow_mixed)
    with atomic_open(path, newline="") as handle:
        writer = csv.DictWriter(handle, COMPARISON_COLUMNS, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return path
