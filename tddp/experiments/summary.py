"""An experiment's summary.csv: one row per trial (and model set), and a trial's score."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tddp.core.files import atomic_open
from tddp.experiments.comparison import write_comparison
from tddp.experiments.revisions import revision_of
from tddp.reporting import RewardSummary


def trial_score(result: Mapping[str, Any]) -> float:
    """One number per trial: the mean reward of its last 10 episodes (on-line) or of its
    test episodes over all model sets (off-line); failed episodes are left out."""
    if result["kind"] == "online":
        return RewardSummary.of(e["reward"] for e in result["episodes"]).last10
    return RewardSummary.of(
        e["reward"] for s in result["model_sets"].values() for e in s["episodes"]
    ).mean


SUMMARY_COLUMNS = (
    "condition",
    "trial",
    "seed",
    "model_set",
    "episodes",
    "failed",
    "mean_reward",
    "min_reward",
    "max_reward",
    "last10_reward",
    "mean_plan_seconds",
    "max_plan_seconds",
    "seconds",
    "revision",
)


def summary_rows(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    groups = (
        {"": result["episodes"]}
        if result["kind"] == "online"
        else {name: s["episodes"] for name, s in result["model_sets"].items()}
    )
    rows = []
    for model_set, episodes in groups.items():
        rewards = RewardSummary.of(e["reward"] for e in episodes)
        plans = [e["plan_seconds"] for e in episodes]
        given = rewards.count > 0
        rows.append(
            {
                "condition": result["condition"],
                "trial": result["trial"],
                "seed": result["seed"],
                "model_set": model_set,
                "episodes": len(episodes),
                "failed": sum(e["status"] == "failed" for e in episodes),
                "mean_reward": rewards.mean if given else "",
                "min_reward": rewards.min if given else "",
                "max_reward": rewards.max if given else "",
                "last10_reward": rewards.last10 if given else "",
                "mean_plan_seconds": np.mean(plans) if plans else "",
                "max_plan_seconds": max(plans) if plans else "",
                "seconds": round(result["seconds"], 3),
                "revision": revision_of(result),
            }
        )
    return rows


def write_summary(
    directory: Path,
    results: list[Mapping[str, Any]],
    baseline: str | None = None,
    allow_mixed: bool = False,
) -> Path:
    """Write summary.csv (a row per trial and model set, with the revision it ran at) and
    comparison.csv (a row per condition and model set, paired with ``baseline``; see
    `comparison_rows`, which refuses trials of several revisions unless ``allow_mixed``)."""
    write_comparison(directory, results, baseline, allow_mixed)
    path = directory / "summary.csv"
    order = {}
    with atomic_open(path, newline="") as handle:
        writer = csv.DictWriter(handle, SUMMARY_COLUMNS)
        writer.writeheader()
        for result in sorted(
            results, key=lambda r: (order.setdefault(r["condition"], len(order)), r["trial"])
        ):
            writer.writerows(summary_rows(result))
    return path


def best_reward(results: list[Mapping[str, Any]]) -> float | None:
    """The best possible total reward the conditions' tasks declare, when they all agree."""
    declared = {(r.get("configuration", {}).get("task") or {}).get("best_reward") for r in results}
    return declared.pop() if len(declared) == 1 else None


def reachable_reward(results: list[Mapping[str, Any]]) -> float | None:
    """The total reward reachable in practice that the conditions' tasks declare
    (``reward_reference.reachable``), when they all agree; None where none declares it."""
    declared = {
        ((r.get("configuration", {}).get("task") or {}).get("reward_reference") or {}).get(
            "reachable"
        )
        for r in results
    }
    return declared.pop() if len(declared) == 1 else None
