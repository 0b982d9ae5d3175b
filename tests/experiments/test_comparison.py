"""comparison.csv rows from trial results: scores, failure rates, paired differences."""

from __future__ import annotations

import csv

import pytest

from tddp.experiments.comparison import comparison_rows, write_comparison
from tddp.experiments.statistics import mean_se, paired_difference, wilson


def _offline(condition, trial, rewards):
    episodes = [{"reward": r, "status": "done" if r is not None else "failed"} for r in rewards]
    return {
        "kind": "offline",
        "condition": condition,
        "trial": trial,
        "model_sets": {"Model-2": {"episodes": episodes}},
    }


def _online(condition, trial, rewards):
    return {
        "kind": "online",
        "condition": condition,
        "trial": trial,
        "episodes": [{"reward": r, "status": "done"} for r in rewards],
    }


def test_offline_rows_hold_mean_se_wilson_and_the_paired_difference():
    base = {0: [0.5, -0.1], 1: [0.2, 0.4], 2: [0.9, 0.7]}
    other = {0: [0.6, 0.2], 1: [-0.3, None], 2: [1.0, 0.8]}
    results = [_offline("B", t, r) for t, r in other.items()]
    results += [_offline("A", t, r) for t, r in base.items()]
    rows = {r["condition"]: r for r in comparison_rows(results, baseline="A")}
    scores_a = [0.2, 0.3, 0.8]
    scores_b = [0.4, -0.3, 0.9]  # trial 1: the failed episode is left out
    assert rows["A"]["mean_score"] == pytest.approx(mean_se(scores_a)[0])
    assert rows["A"]["se_score"] == pytest.approx(mean_se(scores_a)[1])
    assert (rows["A"]["failures"], rows["A"]["episodes"]) == (1, 6)
    assert (rows["A"]["failure_low"], rows["A"]["failure_high"]) == pytest.approx(wilson(1, 6))
    assert (rows["B"]["failures"], rows["B"]["episodes"], rows["B"]["unfinished"]) == (1, 5, 1)
    expected = paired_difference(scores_b, scores_a)
    assert rows["B"]["difference"] == pytest.approx(expected.mean)
    assert (rows["B"]["difference_low"], rows["B"]["difference_high"]) == pytest.approx(
        (expected.low, expected.high)
    )
    assert (rows["B"]["wins"], rows["B"]["losses"], rows["B"]["ties"]) == (2, 1, 0)
    assert rows["A"]["baseline"] == "" and "difference" not in rows["A"]


def test_online_trials_are_judged_on_their_last_ten_episodes(tmp_path):
    early = [-1.0] * 20
    results = [_online("Sum/Grad", t, early + [0.5 + t] * 10) for t in range(3)]
    results += [_online("Sum/CMA", t, early + [0.4 + t] * 10) for t in range(3)]
    rows = {r["condition"]: r for r in comparison_rows(results)}
    assert rows["Sum/Grad"]["failures"] == 0 and rows["Sum/Grad"]["episodes"] == 30
    assert rows["Sum/Grad"]["mean_score"] == pytest.approx(1.5)
    assert rows["Sum/CMA"]["baseline"] == "Sum/Grad"  # the first condition by default
    assert rows["Sum/CMA"]["difference"] == pytest.approx(-0.1)
    assert rows["Sum/CMA"]["losses"] == 3
    path = write_comparison(tmp_path, results)
    written = list(csv.DictReader(path.open()))
    assert [r["condition"] for r in written] == ["Sum/Grad", "Sum/CMA"]
    assert written[0]["difference"] == ""


def test_unpaired_trials_are_left_out_of_the_difference():
    results = [_offline("A", t, [0.1 * t]) for t in range(4)]
    results += [_offline("B", t, [0.2 * t]) for t in (1, 3, 5)]
    rows = {r["condition"]: r for r in comparison_rows(results)}
    assert rows["B"]["paired_trials"] == 2 and rows["B"]["trials"] == 3
    assert rows["B"]["difference"] == pytest.approx((0.2 - 0.1 + 0.6 - 0.3) / 2)
    assert comparison_rows([]) == []
