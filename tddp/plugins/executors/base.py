"""What an executor plugin implements: run one function over many items, in parallel.

``map(function, items)`` yields one `Outcome` per item, in the order the items
complete (not the order given). ``function`` is a module-level function (it is pickled by
reference and imported in the workers) and every item is picklable data (dicts, lists,
numbers, strings, pydantic models). An exception raised by ``function`` does not stop the
others: it comes back as the item's ``error`` (the formatted traceback). ``close()``
releases the workers (also on leaving a ``with`` block).
"""

from __future__ import annotations

import contextlib
import os
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from tddp.core.protocols import PluginConfig

# Each worker runs one trial at a time: one BLAS thread each, so that N workers use N cores.
SINGLE_THREAD = {
    name: "1"
    for name in (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "NUMEXPR_NUM_THREADS",
    )
}


@contextlib.contextmanager
def single_threaded_environment() -> Iterator[None]:
    """Set `SINGLE_THREAD` in ``os.environ`` while workers are started (they inherit
    it), then put the previous values back."""
    saved = {name: os.environ.get(name) for name in SINGLE_THREAD}
    os.environ.update(SINGLE_THREAD)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@dataclass
class Outcome:
    """The result of ``function(items[index])``, or the traceback of its exception."""

    index: int
    value: Any = None
    error: str | None = None


class Executor:
    """Base of the executor plugins; built as ``cls(config, None)``."""

    Config: ClassVar[type[PluginConfig]] = PluginConfig

    def __init__(self, config: PluginConfig, context: Any = None):
        self.config = config

    @property
    def workers(self) -> int:
        """How many items run at the same time (at most)."""
        return default_workers()

    def map(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers (the pool, cluster or instance this executor started)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def call(function: Callable[[Any], Any], index: int, item: Any) -> Outcome:
    """``function(item)`` as an `Outcome`, the exception caught (used in workers)."""
    try:
        return Outcome(index, function(item))
    except Exception:
        return Outcome(index, error=traceback.format_exc())


def missing_extra(library: str, extra: str) -> ImportError:
    return ImportError(
        f"the {extra!r} executor needs {library}, which is not installed; "
        f'install it with: pip install "tddp[{extra}]"'
    )
