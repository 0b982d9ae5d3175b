"""comparison.csv rows from trial results: scores, failure rates, paired differences."""

from __future__ import annotations

import csv
import json
import math

import pytest

from tddp.core.errors import TddpError
from tddp.experiments.comparison import comparison_rows, folder_results, write_comparison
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


def _timed(condition, trial, rewards, plan):
    result = _online(condition, trial, rewards)
    for episode, seconds in zip(result["episodes"], plan, strict=True):
        episode["plan_seconds"] = seconds
    return result


def test_an_episode_window_judges_the_trials_on_those_episodes():
    # trial t: episodes 1-10 at -1, 11-20 at t (A) or t + 0.5 (B), 21-30 at 1
    rewards = {t: [-1.0] * 10 + [float(t)] * 10 + [1.0] * 10 for t in range(3)}
    results = [_online("A", t, r) for t, r in rewards.items()]
    results += [
        _online("B", t, r[:10] + [x + 0.5 for x in r[10:20]] + r[20:]) for t, r in rewards.items()
    ]
    rows = {r["condition"]: r for r in comparison_rows(results, episodes=(11, 20))}
    assert rows["A"]["mean_score"] == pytest.approx(1.0)  # mean of 0, 1, 2
    assert rows["A"]["episodes"] == 30 and rows["A"]["failures"] == 0
    assert rows["B"]["difference"] == pytest.approx(0.5) and rows["B"]["wins"] == 3
    early = {r["condition"]: r for r in comparison_rows(results, episodes=(1, 10))}
    assert early["A"]["failures"] == 30 and early["B"]["difference"] == pytest.approx(0.0)
    late = {r["condition"]: r for r in comparison_rows(results)}
    assert late["A"]["mean_score"] == pytest.approx(1.0) and late["B"]["ties"] == 3


def test_a_window_outside_the_episodes_or_on_offline_trials_is_refused():
    online = [_online("A", 0, [0.1] * 12)]
    with pytest.raises(TddpError, match="has 12 episodes, the window 5-20 needs 20"):
        comparison_rows(online, episodes=(5, 20))
    with pytest.raises(TddpError, match="1 <= first <= last"):
        comparison_rows(online, episodes=(3, 2))
    with pytest.raises(TddpError, match="off-line trial is judged on all its test episodes"):
        comparison_rows([_offline("A", 0, [0.1])], episodes=(1, 1))


def test_plan_seconds_is_the_mean_over_the_judged_episodes_with_a_reward():
    results = [_timed("A", 0, [0.1] * 10 + [0.2, None], [9.0] * 10 + [0.5, 100.0])]
    rows = comparison_rows(results, episodes=(11, 12))
    assert rows[0]["plan_seconds"] == pytest.approx(0.5)  # the failed episode left out
    assert rows[0]["unfinished"] == 1


def test_folder_results_reads_a_collection_in_its_experiment_order(tmp_path):
    (tmp_path / "experiment.yaml").write_text("conditions:\n  Z/first:\n  A/second: {}\n")
    for condition, folder in (("A/second", "A-second"), ("Z/first", "Z-first")):
        for trial in (1, 0):
            path = tmp_path / "trials" / folder / str(trial) / "result.json"
            path.parent.mkdir(parents=True)
            path.write_text(json.dumps(_online(condition, trial, [0.1 * trial])))
    order, results = folder_results(tmp_path)
    assert order == ["Z/first", "A/second"]
    assert [(r["condition"], r["trial"]) for r in results] == [
        ("Z/first", 0),
        ("Z/first", 1),
        ("A/second", 0),
        ("A/second", 1),
    ]
    with pytest.raises(TddpError, match="no experiment.json or experiment.yaml"):
        folder_results(tmp_path / "trials")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "experiment.yaml").write_text("conditions: {A: }\n")
    with pytest.raises(TddpError, match="no complete trial"):
        folder_results(tmp_path / "empty")


def _collection(tmp_path, trials: int):
    tmp_path.mkdir()
    (tmp_path / "experiment.yaml").write_text("conditions:\n  A:\n  B:\n")
    for condition, shift in (("A", 0.0), ("B", -0.1)):
        for trial in range(trials):
            path = tmp_path / "trials" / condition / str(trial) / "result.json"
            path.parent.mkdir(parents=True)
            rewards = [0.2 + shift + 0.03 * trial + 0.01 * k for k in range(10)]
            path.write_text(json.dumps(_online(condition, trial, rewards)))
    return tmp_path


def test_below_three_trials_the_warning_comes_first_and_no_interval_is_given(tmp_path):
    from typer.testing import CliRunner

    from tddp.cli import app

    folder = _collection(tmp_path / "two", 2)
    outcome = CliRunner().invoke(app, ["compare", str(folder)])
    assert outcome.exit_code == 0, outcome.output
    text = outcome.output
    assert "cannot be compared" in text
    assert text.index("cannot be compared") < text.index("mean score")
    row = next(line for line in text.splitlines() if line.strip("│ ").startswith("B "))
    assert "(no interval: 2 trials)" in row and "[" not in row, row
    markdown = CliRunner().invoke(app, ["compare", str(folder), "--markdown"]).output
    assert "(no interval: 2 trials)" in markdown
    rows = {r["condition"]: r for r in comparison_rows(folder_results(folder)[1])}
    assert math.isnan(rows["B"]["difference_low"]) and math.isnan(rows["B"]["difference_high"])
    assert rows["B"]["difference"] == pytest.approx(-0.1)
    # From 3 trials on, the interval is back and nothing is said about too few trials.
    three = CliRunner().invoke(app, ["compare", str(_collection(tmp_path / "three", 3))])
    assert "cannot be compared" not in three.output and "no interval" not in three.output
    row = next(line for line in three.output.splitlines() if line.strip("│ ").startswith("B "))
    assert "[" in row, row
