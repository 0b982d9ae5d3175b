"""Pure functions of the St5 measurements: reward windows, landscape look-up, failure causes.

Used by ``landscape.py``, ``learners.py`` and ``models.py`` in this folder and tested by
``paper/why-st5/test_why_st5.py``. Nothing here simulates or reads a database.
"""

from __future__ import annotations

import gzip
import math
import shutil
from pathlib import Path

import numpy as np

AMOUNT_PER_BALL = 0.0055  # the pouring task's amount unit (tddp_pouring.AMOUNT_PER_BALL)
TARGET_BALLS = 55  # flow control stops at 0.3 received: ceil(0.3 / 0.0055) balls
SPILL_LIMIT = 5  # balls; flow control stops at this many spilled (sm1's rule)
PUSH_LIMIT = 0.01  # m; a receiver moved farther than this by x2 was pushed
RECEIVER_HALF_WIDTH = 0.15  # m; the default receiver is 0.3 m wide inside (x)

FAILURE_CAUSES = ("pushed", "missed", "spilled", "too little")


def window(xs, values, threshold: float) -> list[tuple[float, float]]:
    """The intervals of x where the piecewise-linear curve through (xs, values) exceeds
    ``threshold``: crossings are interpolated between grid points, and an interval that
    reaches an end of the grid stops there.

    Raises:
        ValueError: fewer than 2 points, lengths differ, xs not strictly increasing, or a
            value that is not finite.
    """
    x = np.asarray(xs, float)
    v = np.asarray(values, float)
    if x.ndim != 1 or x.shape != v.shape or x.size < 2:
        raise ValueError(
            f"window: need two 1-D arrays of equal length >= 2, got {x.shape}, {v.shape}"
        )
    if not np.all(np.diff(x) > 0):
        raise ValueError("window: the x values must be strictly increasing")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise ValueError("window: every x and value must be finite")
    above = v > threshold
    intervals: list[tuple[float, float]] = []
    start = float(x[0]) if above[0] else None
    for i in range(1, x.size):
        if above[i] == above[i - 1]:
            continue
        # linear crossing between points i-1 and i
        t = (threshold - v[i - 1]) / (v[i] - v[i - 1])
        crossing = float(x[i - 1] + t * (x[i] - x[i - 1]))
        if above[i]:
            start = crossing
        else:
            intervals.append((start, crossing))
            start = None
    if start is not None:
        intervals.append((start, float(x[-1])))
    return intervals


def width(intervals) -> float:
    """Total length of a list of (low, high) intervals."""
    return float(sum(high - low for low, high in intervals))


def best_x(xs, values) -> float:
    """The x of the largest value (the first one on ties)."""
    v = np.asarray(values, float)
    if not np.all(np.isfinite(v)):
        raise ValueError("best_x: every value must be finite")
    return float(np.asarray(xs, float)[int(np.argmax(v))])


def line_fit(xs, ys) -> dict[str, float]:
    """Least-squares line y = intercept + slope x with the slope's standard error."""
    x = np.asarray(xs, float)
    y = np.asarray(ys, float)
    if x.size < 3 or x.shape != y.shape:
        raise ValueError("line_fit: need at least 3 (x, y) pairs of equal length")
    design = np.column_stack([np.ones_like(x), x])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    residual = y - design @ coef
    dof = x.size - 2
    sigma2 = float(residual @ residual) / dof
    cov = sigma2 * np.linalg.inv(design.T @ design)
    return {
        "intercept": float(coef[0]),
        "slope": float(coef[1]),
        "slope_se": float(math.sqrt(cov[1, 1])),
        "residual_sd": float(math.sqrt(sigma2)),
    }


def grid_value(grid_x, grid_y, values, x, y) -> np.ndarray:
    """Bilinear interpolation of ``values[i, j]`` at (grid_x[i], grid_y[j]), at the points
    (x, y); points outside the grid take the nearest edge's value (clipped)."""
    gx, gy = np.asarray(grid_x, float), np.asarray(grid_y, float)
    table = np.asarray(values, float)
    if table.shape != (gx.size, gy.size):
        raise ValueError(
            f"grid_value: values have shape {table.shape}, grid is {gx.size}x{gy.size}"
        )
    px = np.clip(np.asarray(x, float), gx[0], gx[-1])
    py = np.clip(np.asarray(y, float), gy[0], gy[-1])
    i = np.clip(np.searchsorted(gx, px, side="right") - 1, 0, gx.size - 2)
    j = np.clip(np.searchsorted(gy, py, side="right") - 1, 0, gy.size - 2)
    tx = (px - gx[i]) / (gx[i + 1] - gx[i])
    ty = (py - gy[j]) / (gy[j + 1] - gy[j])
    return (
        table[i, j] * (1 - tx) * (1 - ty)
        + table[i + 1, j] * tx * (1 - ty)
        + table[i, j + 1] * (1 - tx) * ty
        + table[i + 1, j + 1] * tx * ty
    )


def balls(amount: float) -> int:
    """An amount (0.0055 per ball) as a whole number of balls."""
    return int(round(abs(amount) / AMOUNT_PER_BALL))


def displacement(x2) -> float:
    """How far the receiver had moved by x2 (m), from x2's arctan terms d_rcv_x, d_rcv_y."""
    x2 = np.asarray(x2, float)
    return math.hypot(math.tan(x2[0]), math.tan(x2[1]))


def failure_cause(x2, x4) -> str | None:
    """Why an St5 episode failed, from its recorded x2 and x4; None if it filled.

    In this order (the first that applies):

    * ``pushed``: the receiver had moved more than 1 cm by x2 (before the pour began),
      i.e. ``hypot(tan x2.d_rcv_x, tan x2.d_rcv_y) > 0.01`` m;
    * ``missed``: at least 5 balls spilled (flow control's stop rule) and at most 2 in
      the receiver: the stream fell beside it;
    * ``spilled``: at least 5 spilled, and more than 2 but fewer than 55 received: part of
      the stream went in, then the spill rule stopped the pour;
    * ``too little``: fewer than 55 balls (0.3) received with fewer than 5 spilled:
      flow control timed out (40 s) or the source ran empty;
    * ``None``: 55 or more received and not pushed (flow control's target reached).
    """
    x4 = np.asarray(x4, float)
    moved = displacement(x2)
    received, spilled = balls(x4[0]), balls(x4[1])
    if moved > PUSH_LIMIT:
        return "pushed"
    if spilled >= SPILL_LIMIT:
        return "missed" if received <= 2 else "spilled" if received < TARGET_BALLS else None
    if received < TARGET_BALLS:
        return "too little"
    return None


def stream_side(x3) -> str:
    """Where the filtered flow centre was relative to the receiver's inside in x, from x3:
    ``short`` (before its near wall), ``inside`` or ``past`` (beyond its far wall)."""
    offset = math.tan(float(np.asarray(x3, float)[0]))
    if offset < -RECEIVER_HALF_WIDTH:
        return "short"
    if offset > RECEIVER_HALF_WIDTH:
        return "past"
    return "inside"


def unpacked(gz: Path, directory: Path) -> Path:
    """``gz`` (a gzip-compressed database) decompressed into ``directory``; returns the path."""
    target = Path(directory) / gz.with_suffix("").name
    target.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(gz, "rb") as source, open(target, "wb") as out:
        shutil.copyfileobj(source, out)
    return target
