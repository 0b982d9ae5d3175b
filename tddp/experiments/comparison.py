"""An experiment's comparison.csv: every condition over its trials, and against a baseline.

One row per condition (and model set, off-line): the per-trial score's mean ± SE over
the trials, the failure rate (episodes with total reward < 0) with its 95 % Wilson
interval, and the paired difference from the baseline condition (the first one of the
file) over the trials both have, with a bootstrap 95 % interval and win counts.

A trial's score is the mean reward of the episodes it is judged on: off-line, its test
episodes of that model set; on-line, its last 10 episodes (the learned policy) or, with
``episodes=(first, last)``, the episodes of that window (1-based, inclusive: e.g. the
early phase of a learning curve). The failure rate and the mean planning time per
episode count the same episodes; episodes that failed to run (no reward) are left out
of all three and counted in ``unfinished``.

Every row names the revisions its trials were run at (``revisions``); trials of several
revisions are refused unless ``allow_mixed`` (`tddp.experiments.revisions`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tddp.core.errors import TddpError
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
    "plan_seconds",
)


def judged_episodes(
    result: Mapping[str, Any], episodes: tuple[int, int] | None = None
) -> dict[str, list[Mapping[str, Any]]]:
    """The episodes a trial is judged on, per model set (``""`` for an on-line trial).

    Args:
        result: a trial's result.json.
        episodes: on-line only, the window ``(first, last)`` of episode numbers (1-based,
            inclusive) instead of the last 10; it must lie within the trial's episodes.

    Raises:
        TddpError: a window for an off-line trial, or one the trial's episodes do not cover.
    """
    where = f"{result.get('condition')!r} trial {result.get('trial')}"
    if result["kind"] != "online":
        if episodes is not None:
            raise TddpError(
                f"{where}: an episode window compares on-line trials; an off-line trial is "
                "judged on all its test episodes"
            )
        return {name: list(s["episodes"]) for name, s in result["model_sets"].items()}
    recorded = list(result["episodes"])
    if episodes is None:
        return {"": recorded[-RECENT:]}
    first, last = episodes
    if not 1 <= first <= last:
        raise TddpError(f"episode window {first}-{last}: need 1 <= first <= last")
    if last > len(recorded):
        raise TddpError(
            f"{where}: has {len(recorded)} episodes, the window {first}-{last} needs {last}"
        )
    return {"": recorded[first - 1 : last]}


def comparison_rows(
    results: list[Mapping[str, Any]],
    baseline: str | None = None,
    allow_mixed: bool = False,
    episodes: tuple[int, int] | None = None,
) -> list[dict[str, Any]]:
    """The rows of comparison.csv for trial ``results`` (each a trial's result.json).

    Args:
        results: trial results of any conditions, in any order.
        baseline: the condition the others are paired with (default: the first
            condition in ``results``); trials are paired by their trial number.
        allow_mixed: compare trials run at different revisions (refused otherwise,
            with a `TddpError` naming the mix).
        episodes: on-line, judge every trial on this window of episodes (1-based,
            inclusive) instead of its last 10 (`judged_episodes`).
    """
    check_revisions(results, allow_mixed)
    revisions: dict[tuple[str, str], dict[str, None]] = {}
    scores: dict[tuple[str, str], dict[int, float]] = {}
    counts: dict[tuple[str, str], list[int]] = {}  # [episodes, unfinished, failures]
    planning: dict[tuple[str, str], list[float]] = {}
    for result in results:
        for model_set, judged in judged_episodes(result, episodes).items():
            key = (result["condition"], model_set)
            revisions.setdefault(key, {})[revision_of(result)] = None
            rewards = [e["reward"] for e in judged if e.get("reward") is not None]
            planning.setdefault(key, []).extend(
                float(e["plan_seconds"])
                for e in judged
                if e.get("reward") is not None and e.get("plan_seconds") is not None
            )
            tally = counts.setdefault(key, [0, 0, 0])
            tally[0] += len(rewards)
            tally[1] += len(judged) - len(rewards)
            tally[2] += sum(r < 0 for r in rewards)
            if rewards:
                scores.setdefault(key, {})[int(result["trial"])] = sum(rewards) / len(rewards)
    if not counts:
        return []
    conditions = list(dict.fromkeys(c for c, _ in counts))
    baseline = conditions[0] if baseline is None else baseline
    rows = []
    for key, (judged_count, unfinished, failures) in counts.items():
        condition, model_set = key
        trial_scores = scores.get(key, {})
        mean, se = mean_se(list(trial_scores.values())) if trial_scores else (math.nan,) * 2
        low, high = wilson(failures, judged_count) if judged_count else (math.nan, math.nan)
        row = {
            "condition": condition,
            "model_set": model_set,
            "trials": len(trial_scores),
            "mean_score": mean,
            "se_score": se,
            "episodes": judged_count,
            "unfinished": unfinished,
            "failures": failures,
            "failure_rate": failures / judged_count if judged_count else math.nan,
            "failure_low": low,
            "failure_high": high,
            "baseline": "",
            "revisions": " ".join(revisions[key]),
            "plan_seconds": (
                sum(planning[key]) / len(planning[key]) if planning.get(key) else math.nan
            ),
        }
        base = scores.get((baseline, model_set), {})
        common = sorted(set(base) & set(trial_scores))
        if condition != baseline and common:
            diff = paired_difference([trial_scores[t] for t in common], [base[t] for t in common])
            row.update(
                diff.columns(),
                baseline=baseline,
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


def folder_results(directory: str | Path) -> tuple[list[str], list[dict[str, Any]]]:
    """The conditions (in the experiment's order) and complete trial results of a folder.

    ``directory`` is a results folder of `tddp experiment` (its experiment.json gives the
    order) or a collection (`tddp.experiments.carry`: experiment.yaml and the trials'
    result.json files only; the order of its ``conditions`` mapping).

    Raises:
        TddpError: no experiment file, or no complete trial.
    """
    import yaml

    from tddp.core.files import read_json
    from tddp.core.loader import read_yaml

    directory = Path(directory)
    meta, source = directory / "experiment.json", directory / "experiment.yaml"
    try:
        if meta.is_file():
            order = [c["name"] for c in read_json(meta, "experiment.json")["conditions"]]
        elif source.is_file():
            order = [str(name) for name in (read_yaml(source)[0] or {})["conditions"]]
        else:
            raise TddpError(
                f"{directory}: not a results folder or collection of `tddp experiment` "
                "(no experiment.json or experiment.yaml)"
            )
    except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError) as error:
        raise TddpError(f"{directory}: its experiment file is not readable: {error}") from None
    results = []
    for path in sorted(directory.glob("trials/*/*/result.json")):
        if not path.parent.name.isdigit():
            continue
        try:
            result = read_json(path, "a trial's result")
        except OSError as error:
            raise TddpError(f"{path}: not readable as a trial's result: {error}") from None
        if not isinstance(result, dict):
            raise TddpError(f"{path}: not a trial's result (a JSON {type(result).__name__})")
        results.append(result)
    if not results:
        raise TddpError(f"{directory}: no complete trial (no trials/*/*/result.json)")
    rank = {name: n for n, name in enumerate(order)}
    results.sort(key=lambda r: (rank.get(r["condition"], len(rank)), int(r["trial"])))
    present = list(dict.fromkeys(r["condition"] for r in results))
    return [c for c in order if c in present] + [c for c in present if c not in rank], results
