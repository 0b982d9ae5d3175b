"""Episodes to reach a reward level: the trailing mean, censoring, and the paired rows."""

from __future__ import annotations

import pytest

from tddp.core.errors import TddpError
from tddp.experiments.reach import episodes_to_reach, median_text, reach_rows


def _online(condition, trial, rewards, git="abc1234"):
    return {
        "kind": "online",
        "condition": condition,
        "trial": trial,
        "episodes": [{"index": i, "reward": r} for i, r in enumerate(rewards)],
        "git": git,
    }


def test_the_first_episode_whose_trailing_mean_reaches_the_level():
    rewards = [0.0, 0.0, 0.3, 0.0, 0.3, 0.3]
    # window 2: means 0, 0.15, 0.15, 0.15, 0.3 at episodes 2..6
    assert episodes_to_reach(rewards, 0.2, window=2) == 6
    assert episodes_to_reach(rewards, 0.15, window=2) == 3
    # window 1 is the episode itself
    assert episodes_to_reach(rewards, 0.3, window=1) == 3
    # a lucky first episode does not count before a whole window is there
    assert episodes_to_reach([1.0, 0.0, 0.0], 0.5, window=2) == 2
    assert episodes_to_reach([1.0, -2.0, 0.0], 0.5, window=2) is None


def test_episodes_that_failed_to_run_are_left_out_of_the_mean():
    assert episodes_to_reach([0.0, None, 0.4], 0.2, window=2) == 3  # mean over [0.4]
    assert episodes_to_reach([None, None], 0.0, window=2) is None


def test_a_bad_window_or_level_is_refused():
    with pytest.raises(TddpError, match="window must be at least 1"):
        episodes_to_reach([0.0], 0.0, window=0)
    with pytest.raises(TddpError, match="finite reward"):
        episodes_to_reach([0.0], float("nan"))


def test_rows_count_reached_trials_and_pair_censored_ones_as_n_plus_one():
    fast = [_online("Fast", t, [0.0] * t + [1.0] * (6 - t)) for t in range(4)]  # 1..4
    never = [_online("Never", t, [0.0] * 6) for t in range(4)]
    rows = reach_rows(fast + never, level=0.5, window=1)
    base, other = rows
    assert (base["condition"], base["reached"], base["trials"]) == ("Fast", 4, 4)
    assert base["median_episodes"] == 2.5 and median_text(base) == "2.5"
    assert base["reached_low"] == pytest.approx(0.5101, abs=1e-3) and base["reached_high"] == 1
    assert other["reached"] == 0 and median_text(other) == "> 6"
    # censored at 7: differences 7-1, 7-2, 7-3, 7-4
    assert other["difference"] == pytest.approx(4.5)
    assert (other["earlier"], other["later"]) == (0, 4)
    assert other["difference_low"] <= 4.5 <= other["difference_high"]


def test_offline_trials_mixed_lengths_and_revisions_are_refused():
    offline = {"kind": "offline", "condition": "A", "trial": 0, "model_sets": {}, "git": "a"}
    with pytest.raises(TddpError, match="on-line trials only"):
        reach_rows([offline], 0.1)
    with pytest.raises(TddpError, match="trials of equal length"):
        reach_rows([_online("A", 0, [0.0] * 5), _online("B", 0, [0.0] * 6)], 0.1)
    with pytest.raises(TddpError, match="revision"):
        reach_rows([_online("A", 0, [0.0] * 5, "aaa"), _online("B", 0, [0.0] * 5, "bbb")], 0.1)
