"""Statistics of experiment summaries: values against closed forms, coverage by Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tddp.experiments.statistics import mean_se, paired_difference, wilson


def test_mean_se_is_the_sample_mean_and_its_standard_error():
    mean, se = mean_se([1.0, 2.0, 4.0, 5.0])
    assert mean == 3.0
    assert se == pytest.approx(math.sqrt(10 / 3) / 2)
    assert math.isnan(mean_se([2.0])[1])


def test_wilson_matches_the_closed_form_and_stays_in_the_unit_interval():
    # 3 of 20: the textbook value (Newcombe 1998, method 3) is 0.0524 … 0.3604.
    low, high = wilson(3, 20)
    assert low == pytest.approx(0.05236, abs=1e-4) and high == pytest.approx(0.36040, abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(0, 10)[1] > 0.2
    assert wilson(10, 10)[1] == 1.0 and wilson(10, 10)[0] < 0.8


def test_wilson_covers_the_true_rate_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    for rate, n in [(0.1, 30), (0.5, 20), (0.3, 200)]:
        counts = rng.binomial(n, rate, size=4000)
        covered = np.mean([lo <= rate <= hi for lo, hi in (wilson(int(c), n) for c in counts)])
        assert 0.92 < covered < 0.99, (rate, n, covered)


def test_paired_difference_counts_wins_and_its_interval_covers_the_true_shift():
    a, b = [1.0, 2.0, 3.0, 4.0], [0.5, 2.0, 3.5, 3.0]
    diff = paired_difference(a, b)
    assert diff.mean == pytest.approx(0.25)
    assert (diff.wins, diff.losses, diff.ties, diff.count) == (2, 1, 1, 4)
    assert diff.low <= diff.mean <= diff.high
    # Paired data with a large shared trial effect: the paired interval is narrow and
    # covers the true shift about 95 % of the time over Monte Carlo repetitions.
    rng = np.random.default_rng(1)
    covered = 0
    repeats = 300
    for _ in range(repeats):
        trial = rng.normal(0, 5.0, 20)
        first = trial + 0.3 + rng.normal(0, 0.2, 20)
        second = trial + rng.normal(0, 0.2, 20)
        result = paired_difference(first, second, resamples=2000, seed=int(rng.integers(1e9)))
        covered += result.low <= 0.3 <= result.high
        assert result.high - result.low < 0.5
    assert 0.88 < covered / repeats < 0.99


def test_paired_difference_excludes_zero_only_for_a_clear_shift():
    rng = np.random.default_rng(2)
    base = rng.normal(size=20)
    assert paired_difference(base + 1.0, base).excludes_zero
    assert not paired_difference(base + rng.normal(0, 1, 20) * 1e-3, base + 0.0).low > 0.1


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: paired_difference([1.0, 2.0], [1.0]), "2 and 1 values"),
        (lambda: paired_difference([], []), "no pairs"),
        (lambda: paired_difference([1.0, float("nan")], [1.0, 2.0]), "not finite"),
        (lambda: mean_se([]), "no values"),
        (lambda: wilson(3, 0), "at least one"),
        (lambda: wilson(5, 4), "5 successes out of 4"),
    ],
)
def test_bad_input_is_a_clear_error(call, message):
    with pytest.raises(ValueError, match=message):
        call()
