"""paper/fig8-nn-long/timing.py's pure functions: window means, growth, complete trials.

Imported by its bare name: pytest puts this folder first on ``sys.path`` to import
this file, as Python does when it runs ``timing.py``.
"""

from __future__ import annotations

import math

import pytest
import timing


def test_window_means_average_each_trial_then_over_trials():
    series = [[1.0, 3.0, 5.0, 7.0, 9.0], [3.0, 5.0, 7.0, 9.0, 11.0]]
    rows = timing.window_means(series, width=2)
    assert [(r["first"], r["last"]) for r in rows] == [(1, 2), (3, 4), (5, 5)]
    assert [r["mean"] for r in rows] == [3.0, 7.0, 10.0]
    assert rows[0]["se"] == pytest.approx(1.0)  # trial means 2 and 4: SD sqrt(2), SE 1
    one = timing.window_means([[1.0, 2.0]], width=1)
    assert one[0]["mean"] == 1.0 and math.isnan(one[0]["se"])
    with pytest.raises(ValueError, match="at least 1"):
        timing.window_means(series, width=0)
    with pytest.raises(ValueError, match="different lengths"):
        timing.window_means([[1.0], [1.0, 2.0]], width=1)


def test_growth_is_last_over_first_per_trial():
    series = [[1.0] * 3 + [2.0] * 3, [2.0] * 3 + [3.0] * 3]
    g = timing.growth(series, width=3)
    assert g["ratios"] == [2.0, 1.5]
    assert g["mean"] == pytest.approx(1.75)
    assert g["first"] == 1.5 and g["last"] == 2.5
    assert 1.5 <= g["low"] <= g["mean"] <= g["high"] <= 2.0


def test_complete_trials_counts_the_trials_every_condition_has(tmp_path):
    for folder, trials in {"A": [0, 1, 2], "B": [0, 1, 3]}.items():
        for t in trials:
            path = tmp_path / "trials" / folder / str(t) / "result.json"
            path.parent.mkdir(parents=True)
            path.write_text("{}")
    assert timing.complete_trials(tmp_path, ["A", "B"]) == 2
    assert timing.complete_trials(tmp_path, ["A", "C"]) == 0
