"""What an executor plugin implements: run one function over many items, in parallel.

``map(function, items)`` yields one `Outcome` per item, in the order the items
complete (not the order given). ``map_after(function, items, after)`` does the same for
items that depend on others: item ``i`` starts once every item of ``after[i]`` has
completed without error, and ready items start in list order, at most ``workers`` at a
time (so an item early in the list is never queued behind later ones). A plugin gets
that scheduling by implementing ``_submit``, ``_wait`` and ``_cancel`` (the built-in
ones do), else it runs in waves over its ``map``.

``function`` is a module-level function (it is pickled by reference and imported in the
workers) and every item is picklable data (dicts, lists, numbers, strings, pydantic
models). An exception raised by ``function`` does not stop the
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

from tddp.core.errors import MissingExtra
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

    def map_after(
        self,
        function: Callable[[Any], Any],
        items: Sequence[Any],
        after: Sequence[Sequence[int]],
    ) -> Iterator[Outcome]:
        """`map` with dependencies: item ``i`` starts after the items ``after[i]`` succeed.

        Ready items start in the order of ``items``, at most `workers` at once. An item
        whose dependency failed is not run; its `Outcome` names the failed item. A plugin
        that implements only `map` runs the items in waves (each wave the items whose
        dependencies are done), which is correct but leaves workers idle at the end of
        a wave; the built-in plugins start every item as soon as it is ready.
        """
        items = list(items)
        after = [sorted({int(j) for j in deps}) for deps in after]
        if len(after) != len(items):
            raise ValueError(f"after has {len(after)} entries for {len(items)} items")
        for i, deps in enumerate(after):
            bad = [j for j in deps if not 0 <= j < len(items) or j == i]
            if bad:
                raise ValueError(f"item {i} depends on {bad}, not other items of the list")
        if type(self)._submit is Executor._submit:
            yield from self._waves(function, items, after)
            return
        yield from self._scheduled(function, items, after)

    # -- the scheduling of `map_after` ---------------------------------------------------
    def _submit(self, function: Callable[[Any], Any], index: int, item: Any) -> Any:
        """Start ``function(item)``; returns a handle for `_wait` (plugins that can)."""
        raise NotImplementedError

    def _wait(self, handles: list[Any]) -> list[tuple[Any, Outcome]]:
        """Block until at least one of ``handles`` is done; (handle, Outcome) of each."""
        raise NotImplementedError

    def _cancel(self, handles: list[Any]) -> None:
        """Stop ``handles`` that have not run (when the caller stops early)."""

    def _scheduled(self, function, items, after) -> Iterator[Outcome]:
        waiting = {i: set(deps) for i, deps in enumerate(after)}
        running: dict[Any, int] = {}
        failed: dict[int, str] = {}
        try:
            while waiting or running:
                changed = True
                while changed:  # a failure stops everything that depends on it, transitively
                    changed = False
                    for i in sorted(waiting):
                        blocked = sorted(j for j in waiting[i] if j in failed)
                        if blocked:
                            del waiting[i]
                            failed[i] = f"not run: item {blocked[0]} it depends on failed"
                            changed = True
                            yield Outcome(i, error=failed[i])
                ready = sorted(i for i, deps in waiting.items() if not deps)
                for i in ready:
                    # A cluster's workers are known once it is connected (after a submit).
                    if running and len(running) >= max(1, self.workers):
                        break
                    del waiting[i]
                    running[self._submit(function, i, items[i])] = i
                if not running:
                    if waiting:  # a cycle: nothing can start
                        for i in sorted(waiting):
                            yield Outcome(i, error="not run: its dependencies form a cycle")
                        waiting.clear()
                    continue
                for handle, outcome in self._wait(list(running)):
                    index = running.pop(handle)
                    outcome.index = index
                    if outcome.error is not None:
                        failed[index] = outcome.error
                    for deps in waiting.values():
                        if outcome.error is None:
                            deps.discard(index)
                    yield outcome
        finally:
            if running:
                self._cancel(list(running))

    def _waves(self, function, items, after) -> Iterator[Outcome]:
        done: set[int] = set()
        failed: set[int] = set()
        left = list(range(len(items)))
        while left:
            for i in [i for i in left if set(after[i]) & failed]:
                left.remove(i)
                failed.add(i)
                yield Outcome(i, error="not run: an item it depends on failed")
            wave = [i for i in left if set(after[i]) <= done]
            if not wave:
                for i in left:
                    yield Outcome(i, error="not run: its dependencies form a cycle")
                return
            for outcome in self.map(function, [items[i] for i in wave]):
                index = wave[outcome.index]
                outcome.index = index
                (failed if outcome.error is not None else done).add(index)
                yield outcome
            left = [i for i in left if i not in done and i not in failed]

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


def missing_extra(library: str, extra: str) -> MissingExtra:
    """The one-line error of an executor whose optional library is not installed."""
    return MissingExtra(f"the {extra!r} executor", library, extra)
