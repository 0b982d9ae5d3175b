"""Statistics that compare conditions: mean ± SE, Wilson intervals, paired bootstrap.

* `mean_se`: the mean of per-trial scores and its standard error (ddof = 1).
* `wilson`: the 95 % Wilson score interval of a rate (e.g. the failure rate, reward < 0).
* `paired_difference`: the mean of paired differences ``a − b`` over the same trials
  (same seeds, same model databases) with a percentile-bootstrap 95 % interval and the
  win, loss and tie counts.

Below `MIN_PAIRS` paired trials a bootstrap interval is not an interval (with 2 trials it
is little more than the two differences), so the tables leave it out
(`PairedDifference.columns` gives nan bounds) and warn that the conditions cannot be
compared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: The normal quantile of a two-sided 95 % interval.
Z95 = 1.959963984540054

#: The fewest paired trials whose difference gets an interval in the result tables.
MIN_PAIRS = 3


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    array = np.asarray(values, float).reshape(-1)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{what}: {int(np.sum(~np.isfinite(array)))} values are not finite")
    return array


def mean_se(values: Sequence[float]) -> tuple[float, float]:
    """``(mean, standard error)`` of ``values`` (n,); the SE is nan for fewer than 2 values.

    Raises:
        ValueError: no values, or a value that is nan or infinite.
    """
    array = _finite(values, "mean ± SE")
    if array.size == 0:
        raise ValueError("mean ± SE of no values")
    se = float(array.std(ddof=1) / math.sqrt(array.size)) if array.size > 1 else math.nan
    return float(array.mean()), se


def wilson(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of the rate ``successes / trials``.

    Unlike the normal interval it stays within [0, 1] and is not empty at 0 or n.

    Raises:
        ValueError: ``trials`` < 1 or ``successes`` outside 0 … ``trials``.
    """
    if trials < 1:
        raise ValueError(f"Wilson interval of {trials} trials: need at least one")
    if not 0 <= successes <= trials:
        raise ValueError(f"Wilson interval: {successes} successes out of {trials} trials")
    rate = successes / trials
    z2 = z * z
    centre = (rate + z2 / (2 * trials)) / (1 + z2 / trials)
    half = (
        z * math.sqrt(rate * (1 - rate) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    )
    # At 0 and n the bounds are exactly 0 and 1; the formula only reaches them up to rounding.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class PairedDifference:
    """``a − b`` over n paired trials: mean, bootstrap 95 % interval, wins/losses/ties."""

    mean: float
    low: float
    high: float
    wins: int  # trials where a > b
    losses: int  # trials where a < b
    ties: int
    count: int

    def columns(self) -> dict[str, float | int]:
        """The result-table columns of the difference: its pairs, mean and interval; the
        interval's bounds are nan below `MIN_PAIRS` pairs (too few to give one)."""
        shown = self.count >= MIN_PAIRS
        return {
            "paired_trials": self.count,
            "difference": self.mean,
            "difference_low": self.low if shown else math.nan,
            "difference_high": self.high if shown else math.nan,
        }

    @property
    def excludes_zero(self) -> bool:
        """Whether the 95 % interval lies entirely on one side of 0."""
        return self.low > 0 or self.high < 0


def paired_difference(
    a: Sequence[float], b: Sequence[float], resamples: int = 10_000, seed: int = 0
) -> PairedDifference:
    """The mean paired difference ``a − b`` (n,) with a percentile-bootstrap 95 % interval.

    The trials are resampled with replacement ``resamples`` times (generator ``seed``, so
    a report is reproducible); ties are differences of exactly 0.

    Raises:
        ValueError: lengths differ, no pairs, or a value that is nan or infinite.
    """
    first, second = _finite(a, "paired difference (a)"), _finite(b, "paired difference (b)")
    if first.shape != second.shape:
        raise ValueError(f"paired difference of {first.size} and {second.size} values")
    if first.size == 0:
        raise ValueError("paired difference of no pairs")
    diff = first - second
    rng = np.random.default_rng(seed)
    means = diff[rng.integers(0, diff.size, (resamples, diff.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return PairedDifference(
        float(diff.mean()),
        float(low),
        float(high),
        int(np.sum(diff > 0)),
        int(np.sum(diff < 0)),
        int(np.sum(diff == 0)),
        int(diff.size),
    )
