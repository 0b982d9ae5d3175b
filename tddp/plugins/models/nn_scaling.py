"""Per-dimension scaling of the ``nn`` model's inputs and outputs.

ξ = (x − c) / s maps a dimension's bounds (or, where it has none, the range of the data
seen so far) onto [−1, 1]. Ranges are running minima and maxima, exact whatever order
or grouping the samples arrive in, so a model's scaling depends on its sample sequence
alone. Numpy only (no JAX).
"""

from __future__ import annotations

import numpy as np


class Ranges:
    """Running minima and maxima of the first ``count`` inputs (D_in,) and outputs (D_out,)."""

    def __init__(self, input_dim: int, output_dim: int):
        self.count = 0
        self.low = [np.full(input_dim, np.inf), np.full(output_dim, np.inf)]
        self.high = [np.full(input_dim, -np.inf), np.full(output_dim, -np.inf)]

    def copy(self) -> Ranges:
        out = Ranges(0, 0)
        out.count = self.count
        out.low = [a.copy() for a in self.low]
        out.high = [a.copy() for a in self.high]
        return out

    def extend(self, inputs: np.ndarray, outputs: np.ndarray, count: int) -> None:
        """Take rows ``self.count .. count`` of inputs (≥count, D_in) and outputs into account."""
        if count <= self.count:
            return
        for i, values in enumerate((inputs, outputs)):
            rows = values[self.count : count]
            self.low[i] = np.minimum(self.low[i], rows.min(axis=0))
            self.high[i] = np.maximum(self.high[i], rows.max(axis=0))
        self.count = count

    def arrays(self) -> dict[str, np.ndarray]:
        """For a model file: the four range vectors."""
        return {
            "input_low": self.low[0],
            "input_high": self.high[0],
            "output_low": self.low[1],
            "output_high": self.high[1],
        }

    def restore(self, arrays: dict[str, np.ndarray], count: int) -> None:
        """Take back what ``arrays`` wrote, covering the first ``count`` samples."""
        self.low = [np.asarray(arrays["input_low"], float), np.asarray(arrays["output_low"], float)]
        self.high = [
            np.asarray(arrays["input_high"], float),
            np.asarray(arrays["output_high"], float),
        ]
        self.count = count


def _centre_scale(low, high, bounds: np.ndarray, mode: str):
    dim = len(low)
    if mode == "none":
        return np.zeros(dim), np.ones(dim)
    span = bounds[:, 1] - bounds[:, 0]
    bounded = (mode == "bounds") & np.isfinite(span) & (span > 0)
    data_span = high - low
    usable = np.isfinite(data_span) & (data_span > 0)
    centre = np.where(bounded, 0.5 * (bounds[:, 0] + bounds[:, 1]), 0.0)
    scale = np.where(bounded, 0.5 * span, 1.0)
    centre = np.where(~bounded & usable, 0.5 * (low + high), centre)
    # A dimension seen at one value only is centred there, at unit scale.
    centre = np.where(~bounded & ~usable & np.isfinite(low), low, centre)
    scale = np.where(~bounded & usable, 0.5 * data_span, scale)
    return centre, scale


def scaling(ranges: Ranges, bounds: tuple[np.ndarray, np.ndarray], mode: str):
    """(input centre, input scale, output centre, output scale), each (D,), for ``mode``
    ``bounds`` (bounds where finite, else data), ``data`` or ``none``."""
    c_in, s_in = _centre_scale(ranges.low[0], ranges.high[0], bounds[0], mode)
    c_out, s_out = _centre_scale(ranges.low[1], ranges.high[1], bounds[1], mode)
    return c_in, s_in, c_out, s_out
