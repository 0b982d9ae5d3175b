"""The sample store of the learned models (lwr, nn): one process's samples in arrival order.

A store holds inputs (M, D_in) and outputs (M, D_out) in arrays that grow by doubling,
so that M single updates cost amortised O(M) copies, like one update of M samples.
``checked`` is the prologue every learned model's ``update`` runs (shapes, widths,
finiteness); ``put`` writes a batch behind the stored samples without counting it, so
that a model whose update fails after writing (nn's diverging training round) keeps
exactly the samples it had; ``commit`` counts it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tddp.core.errors import TddpError

#: Smallest capacity of a store that holds any sample.
MIN_CAPACITY = 16


def sample_batch(inputs, outputs, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``inputs`` and ``outputs`` as float arrays (M, D_in), (M, D_out); one sample may be
    given as vectors. ``what`` names the model in the error (``"lwr update of ..."``)."""
    x = np.array(inputs, dtype=float, ndmin=1)
    y = np.array(outputs, dtype=float, ndmin=1)
    if x.ndim == 1:
        x = x[None, :]
    if y.ndim == 1:
        y = y[None, :] if len(x) == 1 else y[:, None]
    if x.ndim != 2 or y.ndim != 2 or len(x) != len(y):
        raise TddpError(
            f"{what}: expected inputs (M, D_in) and outputs "
            f"(M, D_out) with the same M, got {x.shape} and {y.shape}"
        )
    return x, y


def check_samples(x: np.ndarray, y: np.ndarray, dims: tuple, what: str, held: int) -> None:
    """Refuse a batch of the wrong width or with a NaN or inf; ``held`` samples are kept."""
    if x.shape[1] != dims[0] or y.shape[1] != dims[1]:
        raise TddpError(
            f"{what}: expected {dims[0]} inputs and "
            f"{dims[1]} outputs per sample, got {x.shape[1]} and {y.shape[1]}"
        )
    for name, values in (("input", x), ("output", y)):
        bad = ~np.isfinite(values)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise TddpError(
                f"{what}: sample {row} of this update has a non-finite "
                f"{name} ({name}[{col}] = {values[row, col]}); no sample was added "
                f"(the model still holds {held})"
            )


def numeric(inputs: np.ndarray, outputs: np.ndarray) -> None:
    """Refuse a model file's sample arrays that are not numbers (``ValueError``)."""
    if inputs.dtype.kind not in "fiu" or outputs.dtype.kind not in "fiu":
        raise ValueError(f"samples of dtype {inputs.dtype}, {outputs.dtype}; expected numbers")


def grow(array: np.ndarray, rows: int) -> np.ndarray:
    """``array`` (n, ...) copied into zeros of (rows, ...): amortised growth of sample stores."""
    out = np.zeros((rows,) + array.shape[1:])
    out[: len(array)] = array
    return out


class SampleStore:
    """Inputs (M, D_in) and outputs (M, D_out) of one process, in arrival order.

    ``inputs`` and ``outputs`` are the whole buffers (their first ``count`` rows are the
    samples; the rows after them are scratch); ``samples()`` gives copies of the samples.
    """

    def __init__(self) -> None:
        self.inputs = np.zeros((0, 0))
        self.outputs = np.zeros((0, 0))
        self.count = 0
        self.dims: tuple[int, int] | None = None

    def shape(self, input_dim: int, output_dim: int) -> None:
        """Fix the widths; an empty store of other widths takes them (a model's dims are
        known from its context, else from its first update)."""
        self.dims = (int(input_dim), int(output_dim))
        if self.inputs.shape[1:] != (self.dims[0],) or self.outputs.shape[1:] != (self.dims[1],):
            self.inputs = np.zeros((0, self.dims[0]))
            self.outputs = np.zeros((0, self.dims[1]))

    @property
    def capacity(self) -> int:
        """Rows the buffers hold (``count`` of them samples)."""
        return len(self.inputs)

    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the stored inputs (M, D_in) and outputs (M, D_out), in arrival order."""
        return self.inputs[: self.count].copy(), self.outputs[: self.count].copy()

    def checked(
        self, inputs, outputs, what: str, set_dims: Callable[[int, int], None]
    ) -> tuple[np.ndarray, np.ndarray]:
        """A batch as float arrays (M, D_in), (M, D_out), refused with ``TddpError`` if
        misshapen, of other widths or non-finite; ``set_dims(D_in, D_out)`` is called
        first when the widths are not known yet. ``what`` names the model in errors."""
        x, y = sample_batch(inputs, outputs, what)
        if self.dims is None:
            set_dims(x.shape[1], y.shape[1])
        check_samples(x, y, self.dims, what, self.count)
        return x, y

    def put(self, x: np.ndarray, y: np.ndarray) -> tuple[int, int]:
        """Write a checked batch behind the samples, not yet counted: (old, new) counts."""
        old, new = self.count, self.count + len(x)
        if new > self.capacity:
            rows = max(new, 2 * self.capacity, MIN_CAPACITY)
            self.inputs = grow(self.inputs, rows)
            self.outputs = grow(self.outputs, rows)
        self.inputs[old:new] = x
        self.outputs[old:new] = y
        return old, new

    def commit(self, count: int) -> None:
        """Count the samples ``put`` wrote up to ``count``."""
        self.count = count

    def load(self, inputs: np.ndarray, outputs: np.ndarray) -> None:
        """Take a model file's samples as they are (no checks: the model re-checks them or
        trusts its own file); refuses arrays that are not numbers."""
        numeric(inputs, outputs)
        self.inputs, self.outputs = inputs.astype(float), outputs.astype(float)
        self.count = len(inputs)
