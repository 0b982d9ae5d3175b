"""Fig. 7's bars say what their whiskers are over: the test episodes of the trials."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tddp.experiments.plots.bars import bars_figure  # noqa: E402


def test_bars_span_every_test_episode_and_the_title_says_so():
    experiment = {
        "name": "tiny",
        "conditions": [{"name": "A"}, {"name": "B"}],
        "offline": {"model_sets": {"M": {}}},
    }
    results = [
        {
            "condition": c,
            "trial": t,
            "model_sets": {
                "M": {
                    "episodes": [
                        {"reward": r + t, "plan_seconds": 0.5} for r in (offset, offset + 1.0)
                    ]
                }
            },
        }
        for c, offset in (("A", 0.0), ("B", 2.0))
        for t in (3, 7)  # two trials, not numbered from 0
    ]
    figure = bars_figure(experiment, results)
    reward_axis = figure.axes[0]
    assert reward_axis.get_title() == (
        "(a) reward per episode — mean, min and max over the test episodes of 2 trials"
    )
    heights = [patch.get_height() for patch in reward_axis.patches]
    # A's episodes: 3, 4, 7, 8 -> mean 5.5; B's: 5, 6, 9, 10 -> 7.5
    np.testing.assert_allclose(heights, [5.5, 7.5])
    whiskers = reward_axis.collections[0].get_segments()
    np.testing.assert_allclose([s[:, 1] for s in whiskers], [[3.0, 8.0], [5.0, 10.0]])
    plt.close(figure)
