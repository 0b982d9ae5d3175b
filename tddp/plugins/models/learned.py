"""What the learned models (lwr, nn) share: checked sample batches, sample stores, files.

Model files are npz of plain arrays plus JSON meta. Nothing is pickled: files are read
with ``allow_pickle=False``, and every way a file can be unreadable or malformed ends in
one [`TddpError`][tddp.TddpError] that names the file.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from tddp.core.errors import TddpError
from tddp.core.protocols import ProcessContext
from tddp.core.schema import MAX_DIMENSIONS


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


def query_belief(mean, cov, dim: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """A predict query as mean (B, dim) and cov (B, dim, dim) — one (dim,) mean, a shared
    (dim, dim) cov and ``cov=None`` (Σ = 0) accepted — refused if misshapen or non-finite."""
    mean = np.asarray(mean, dtype=float)
    if mean.ndim == 1:
        mean = mean[None, :]
    if mean.ndim != 2 or mean.shape[1] != dim:
        raise TddpError(f"{what}: mean must be (B, {dim}), got shape {mean.shape}")
    batch = len(mean)
    if cov is None:
        cov = np.zeros((batch, dim, dim))
    else:
        cov = np.asarray(cov, dtype=float)
        if cov.ndim == 2:
            cov = np.broadcast_to(cov, (batch, dim, dim))
        if cov.shape != (batch, dim, dim):
            raise TddpError(f"{what}: cov must be ({batch}, {dim}, {dim}), got shape {cov.shape}")
    if not (np.isfinite(mean).all() and np.isfinite(cov).all()):
        raise TddpError(f"{what}: the query has a NaN or inf")
    return mean, cov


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


def grow(array: np.ndarray, rows: int) -> np.ndarray:
    """``array`` (n, ...) copied into zeros of (rows, ...): amortised growth of sample stores."""
    out = np.zeros((rows,) + array.shape[1:])
    out[: len(array)] = array
    return out


def write(path: str | Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` and ``meta`` (JSON, stored as the array ``meta``) to ``path``."""
    with open(path, "wb") as handle:
        np.savez(handle, meta=np.array(json.dumps(meta)), **arrays)


def read(
    path: str | Path, kind: str, file_format: str, version: int
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(meta, arrays) of a file written by ``write``, its format and version checked."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        meta = json.loads(str(arrays.pop("meta")[()]))
    except (OSError, ValueError, KeyError) as error:
        raise TddpError(f"{path}: not a readable {kind} model file ({error})") from error
    if not isinstance(meta, dict):
        raise TddpError(f"{path}: not a readable {kind} model file (its meta is not an object)")
    if meta.get("format") != file_format or meta.get("version") != version:
        raise TddpError(
            f"{path}: expected a {file_format} file of version "
            f"{version}, got {meta.get('format')!r} {meta.get('version')!r}"
        )
    return meta, arrays


@contextlib.contextmanager
def malformed(path: str | Path, kind: str) -> Iterator[None]:
    """Turn what building a model from a file's contents raises into one located error."""
    try:
        yield
    except pydantic.ValidationError as error:
        first = error.errors(include_url=False)[0]
        where = ".".join(map(str, first["loc"])) or "config"
        raise TddpError(
            f"{path}: malformed {kind} model file: meta.config.{where}: {first['msg']}"
        ) from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, TddpError) as error:
        what = f"missing {error}" if isinstance(error, KeyError) else str(error)
        raise TddpError(f"{path}: malformed {kind} model file: {what}") from None


def context_to_json(context: Any) -> dict | None:
    """A [`ProcessContext`][tddp.ProcessContext] as JSON (NaN bounds as null)."""
    if not isinstance(context, ProcessContext):
        return None
    fields = asdict(context)
    for key in ("input_bounds", "output_bounds"):
        fields[key] = [
            [None if math.isnan(v) else v for v in row]
            for row in np.asarray(fields[key], float).reshape(-1, 2).tolist()
        ]
    for key in ("inputs", "input_names", "output_names"):
        fields[key] = list(fields[key])
    return fields


def context_from_json(fields: dict | None) -> ProcessContext | None:
    """The inverse of ``context_to_json``; refuses more than MAX_DIMENSIONS names."""
    if fields is None:
        return None
    values = dict(fields)
    for key in ("inputs", "input_names", "output_names"):
        values[key] = tuple(values[key])
        if len(values[key]) > MAX_DIMENSIONS:
            raise ValueError(f"context.{key}: {len(values[key])} names; at most {MAX_DIMENSIONS}")
    for key in ("input_bounds", "output_bounds"):
        values[key] = np.array(
            [[np.nan if v is None else v for v in row] for row in values[key]], dtype=float
        ).reshape(-1, 2)
    return ProcessContext(**values)
