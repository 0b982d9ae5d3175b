"""What the learned models (lwr, nn) share: `LearnedModel` (a `SampleStore`, the
update prologue, dims, errors that name the process, and the frame of the files), checked
predict queries and the model files.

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
from typing import Any, ClassVar

import numpy as np
import pydantic

from tddp.core.errors import TddpError
from tddp.core.protocols import Model, PluginConfig, ProcessContext
from tddp.core.schema import MAX_DIMENSIONS
from tddp.plugins.models.sample_store import SampleStore


class LearnedModel(Model):
    """Base of the models that learn from samples (lwr, nn).

    It holds the samples (``store``, a ``SampleStore``) and the dims (from the context,
    else from the first update), and runs the parts of ``update``, ``save`` and ``load``
    that every learned model shares. A subclass sets ``kind`` (the plugin name in errors),
    ``file_format`` and ``file_version``, extends ``_set_dims`` with what the dims
    decide, and builds itself from a file in ``_from_file``.
    """

    learned = True
    kind: ClassVar[str] = "learned"
    file_format: ClassVar[str] = ""
    file_version: ClassVar[int] = 1

    def __init__(self, config: PluginConfig, context: ProcessContext | None = None):
        super().__init__(config, context)
        self.store = SampleStore()
        self.input_dim: int | None = None
        self.output_dim: int | None = None

    @property
    def sample_count(self) -> int:
        return self.store.count

    @property
    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the stored inputs (M, D_in) and outputs (M, D_out), in arrival order."""
        return self.store.samples()

    def _where(self) -> str:
        return f" of process {self.context.name!r}" if self.context is not None else ""

    def _set_dims(self, input_dim: int, output_dim: int) -> None:
        """Fix the dims; refuses a process without inputs or outputs."""
        self.input_dim, self.output_dim = int(input_dim), int(output_dim)
        if self.input_dim < 1 or self.output_dim < 1:
            raise TddpError(
                f"{self.kind}{self._where()}: needs at least one input and one output "
                f"dimension, got {self.input_dim} and {self.output_dim}"
            )
        self.store.shape(self.input_dim, self.output_dim)

    def _batch(self, inputs, outputs) -> tuple[np.ndarray, np.ndarray] | None:
        """The prologue of ``update``: the checked batch, or None when it is empty."""
        what = f"{self.kind} update{self._where()}"
        x, y = self.store.checked(inputs, outputs, what, self._set_dims)
        return (x, y) if len(x) else None

    def _file_meta(self) -> dict[str, Any]:
        """The meta every learned model's file starts with."""
        return {
            "format": self.file_format,
            "version": self.file_version,
            "config": self.config.model_dump(mode="json"),
            "input_dim": self.input_dim,
            "output_dim": self.output_dim,
            "context": context_to_json(self.context),
        }

    def _dims_from_file(self, meta: dict[str, Any]) -> None:
        """Take a file's dims where the context gave none; refuses dims out of range."""
        if self.input_dim is not None or meta.get("input_dim") is None:
            return
        dims = (meta["input_dim"], meta["output_dim"])
        if not all(isinstance(d, int) and 1 <= d <= MAX_DIMENSIONS for d in dims):
            raise ValueError(f"dimensions {dims}: expected integers 1..{MAX_DIMENSIONS}")
        self._set_dims(*dims)

    @classmethod
    def load(cls, path: str | Path):
        """Read a model written by ``save``; refuses files holding pickled objects."""
        meta, arrays = read(path, cls.kind, cls.file_format, cls.file_version)
        with malformed(path, cls.kind):
            return cls._from_file(meta, arrays)

    @classmethod
    def _from_file(cls, meta: dict[str, Any], arrays: dict[str, np.ndarray]):
        raise NotImplementedError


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
