"""The pure functions behind paper/why-st5: reward windows, grid look-up, failure causes.

pytest imports this file with its folder first on ``sys.path`` (no ``__init__.py``
here), as Python runs a script of the folder, so the scripts import here as they import
each other when run (``python paper/why-st5/models.py``).
"""

from __future__ import annotations

import math

import measures
import numpy as np
import pytest

BALL = measures.AMOUNT_PER_BALL


def test_window_interpolates_crossings_between_grid_points():
    xs = [0.0, 1.0, 2.0, 3.0, 4.0]
    values = [-1.0, 1.0, 3.0, 1.0, -1.0]
    assert measures.window(xs, values, 0.0) == [(0.5, 3.5)]
    assert measures.width(measures.window(xs, values, 0.0)) == pytest.approx(3.0)
    assert measures.window(xs, values, 2.0) == [(1.5, 2.5)]
    assert measures.window(xs, values, 5.0) == []


def test_window_of_several_intervals_stops_at_the_grid_ends():
    intervals = measures.window([0.0, 1.0, 2.0], [1.0, -1.0, 1.0], 0.0)
    assert intervals == [(0.0, 0.5), (1.5, 2.0)]
    assert measures.width(intervals) == pytest.approx(1.0)
    # a value equal to the threshold is not above it
    assert measures.window([0.0, 1.0], [0.0, 0.0], 0.0) == []


@pytest.mark.parametrize(
    "xs, values",
    [([0.0, 0.0, 1.0], [1.0, 2.0, 3.0]), ([0.0, 1.0], [1.0, math.nan]), ([0.0], [1.0]),
     ([0.0, 1.0, 2.0], [1.0, 2.0])],
)  # fmt: skip
def test_window_refuses_bad_grids(xs, values):
    with pytest.raises(ValueError, match="window"):
        measures.window(xs, values, 0.0)


def test_best_x_and_line_fit():
    assert measures.best_x([0.1, 0.2, 0.3], [1.0, 3.0, 3.0]) == 0.2  # first of a tie
    xs = np.linspace(0.5, 0.9, 7)
    fit = measures.line_fit(xs, 0.1 + 0.8 * xs)
    assert fit["slope"] == pytest.approx(0.8)
    assert fit["intercept"] == pytest.approx(0.1)
    assert fit["slope_se"] == pytest.approx(0.0, abs=1e-9)
    noisy = measures.line_fit([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 0.0, 1.0])
    assert noisy["slope"] == pytest.approx(0.2)
    assert noisy["slope_se"] > 0.1


def test_grid_value_is_exact_on_a_plane_and_clips_outside():
    gx, gy = np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0])
    table = 2 * gx[:, None] + 3 * gy[None, :]
    got = measures.grid_value(gx, gy, table, [0.5, 2.0, 3.0], [1.0, 0.5, 2.0])
    assert np.allclose(got, [2 * 0.5 + 3, 2 * 2.0 + 1.5, 12.0])
    assert measures.grid_value(gx, gy, table, [5.0], [-1.0])[0] == pytest.approx(6.0)
    with pytest.raises(ValueError, match="shape"):
        measures.grid_value(gx, gy, table.T, [0.0], [0.0])


def x2_moved(dx: float, dy: float = 0.0) -> np.ndarray:
    return np.array([math.atan(dx), math.atan(dy), 0.0, -0.2, 0.4])


def x4_of(received: int, spilled: int) -> np.ndarray:
    return np.array([received * BALL, -spilled * BALL])


@pytest.mark.parametrize(
    "x2, x4, cause",
    [
        (x2_moved(0.02), x4_of(60, 0), "pushed"),  # a push comes first, even if it filled
        (x2_moved(0.006, 0.006), x4_of(0, 6), "missed"),  # 8.5 mm: not pushed
        (x2_moved(0.0), x4_of(2, 5), "missed"),
        (x2_moved(0.0), x4_of(3, 5), "spilled"),
        (x2_moved(0.0), x4_of(54, 7), "spilled"),
        (x2_moved(0.0), x4_of(30, 4), "too little"),
        (x2_moved(0.0), x4_of(55, 4), None),
        (x2_moved(0.0), x4_of(60, 9), None),  # filled; spilled balls after the stop
    ],
)
def test_failure_cause(x2, x4, cause):
    assert measures.failure_cause(x2, x4) == cause


def test_displacement_and_stream_side():
    assert measures.displacement(x2_moved(0.03, 0.04)) == pytest.approx(0.05)
    assert measures.stream_side([math.atan(-0.2), 0.0, 0.0, 0.4]) == "short"
    assert measures.stream_side([math.atan(0.1), 0.0, 0.0, 0.4]) == "inside"
    assert measures.stream_side([math.atan(0.16), 0.0, 0.0, 0.4]) == "past"
    assert measures.balls(-5 * BALL) == 5


def cell(rcv_x, pour_x, reward, x2=None, x3=None, rcv_y=-0.05):
    return {
        "grid_rcv_x": rcv_x,
        "grid_rcv_y": rcv_y,
        "pour_x": pour_x,
        "reward": reward,
        "states": {"x2": list(x2 if x2 is not None else x2_moved(0.0)), "x3": x3 or [0.0] * 4},
        "stage_rewards": {"x2": -0.5 if x2 is not None else 0.0},
    }


def test_landscape_summary_averages_repetitions_and_finds_windows():
    import landscape

    pour = [0.2, 0.4, 0.6, 0.8]
    rewards = {0.2: (-0.1, -0.1), 0.4: (0.3, 0.5), 0.6: (0.1, 0.1), 0.8: (-0.1, -0.3)}
    cells = [
        cell(x, p, r + (x - 0.5), rcv_y=y)
        for x in (0.5, 0.6, 0.7)
        for p in pour
        for r, y in zip(rewards[p], (-0.05, 0.05), strict=True)
    ]
    summary = landscape.summarise(cells, [0.5, 0.6, 0.7], pour)
    first = summary["per_rcv_x"][0]
    assert first["mean"] == pytest.approx([-0.1, 0.4, 0.1, -0.2])
    assert first["best_pour_x"] == 0.4
    # crossings at 0.2 + 0.2 * 0.1 / 0.5 and 0.6 + 0.2 * 0.1 / 0.3
    assert first["window_positive"] == [pytest.approx((0.24, 0.6 + 0.2 / 3))]
    assert first["width_positive"] == pytest.approx(0.6 + 0.2 / 3 - 0.24)
    assert summary["best_line"]["slope"] == pytest.approx(0.0, abs=1e-12)


def test_landscape_sides_count_pushes_and_short_pours():
    import landscape

    cells = [
        cell(0.7, 0.2, -0.1, x3=[math.atan(-0.3), 0.0, 0.0, 0.4]),  # short, flow short
        cell(0.7, 0.3, -0.1, x3=[math.atan(0.0), 0.0, 0.0, 0.4]),  # short, flow inside
        cell(0.7, 0.9, -0.6, x2=x2_moved(0.5)),  # past, pushed
        cell(0.7, 0.85, -0.1),  # past, not pushed
        cell(0.7, 0.5, 0.3),  # in between: counted on neither side
    ]
    got = landscape.sides(cells)
    assert (got["cells_short"], got["flow_short"]) == (2, 1)
    assert (got["cells_past"], got["pushed_past"]) == (2, 1)
    assert got["median_x2_reward_past"] == pytest.approx(-0.25)
