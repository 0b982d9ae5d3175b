"""paper/skills/selection.py's pure functions: selection shares per window, reward by skill.

Imported by its bare name: pytest puts this folder first on ``sys.path`` to import
this file, as Python does when it runs ``selection.py``.
"""

from __future__ import annotations

import math

import pytest
import selection


def test_window_shares_pool_the_trials_and_skip_missing_selections():
    choices = [
        ["tip", "shake", "shake", None, "shake"],
        ["tip", "tip", "shake", "shake", "tip"],
    ]
    rows = selection.window_shares(choices, "shake", width=2)
    assert [(r["first"], r["last"]) for r in rows] == [(1, 2), (3, 4), (5, 5)]
    assert [(r["chosen"], r["selections"]) for r in rows] == [(1, 4), (3, 3), (1, 2)]
    assert rows[0]["share"] == pytest.approx(0.25)
    assert rows[0]["low"] < 0.25 < rows[0]["high"]
    assert rows[1]["share"] == 1.0 and rows[1]["high"] == 1.0
    with pytest.raises(ValueError, match="at least 1"):
        selection.window_shares(choices, "shake", width=0)


def test_reward_by_skill_counts_only_the_episodes_from_first_on_with_a_reward():
    episodes = [
        {"index": 0, "skill": "tip", "reward": 1.0},
        {"index": 1, "skill": "tip", "reward": 0.2},
        {"index": 2, "skill": "tip", "reward": 0.4},
        {"index": 3, "skill": "shake", "reward": None},
        {"index": 4, "skill": "shake", "reward": -0.1},
    ]
    out = selection.reward_by_skill(episodes, first=2)
    assert out["tip"]["episodes"] == 2 and out["tip"]["mean"] == pytest.approx(0.3)
    assert out["shake"]["episodes"] == 1 and math.isnan(out["shake"]["mean"])
