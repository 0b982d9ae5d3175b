"""``local``: a pool of worker processes on this machine (the default executor)."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal

from pydantic import Field

from tddp.core.registry import executor
from tddp.plugins.executors.base import (
    Executor,
    Outcome,
    call,
    default_workers,
    single_threaded_environment,
)


def _watch_parent(parent: int) -> None:
    """Exit this worker when the process that started the pool is gone (e.g. SIGKILLed)."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="tddp-parent-watch").start()


class _Done:
    """The handle of an item run in this process (``workers: 0``)."""

    def __init__(self, outcome: Outcome):
        self.outcome = outcome


@executor("local")
class LocalExecutor(Executor):
    """A process pool on this machine; workers = cores unless given."""

    class Config(Executor.Config):
        workers: int | None = Field(
            default=None,
            ge=0,
            le=1024,  # processes started on this machine
            description="Worker processes (default: the cores this process may use); "
            "0 runs every item in this process, one after the other.",
        )
        start_method: Literal["spawn", "forkserver", "fork"] = Field(
            default="spawn",
            description="How worker processes start; spawn gives each a fresh interpreter.",
        )

    def __init__(self, config: Config, context: Any = None):
        super().__init__(config, context)
        self._pool: ProcessPoolExecutor | None = None

    @property
    def workers(self) -> int:
        return default_workers() if self.config.workers is None else self.config.workers

    def map(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        items = list(items)
        if not items:
            return
        if self.workers == 0:
            for index, item in enumerate(items):
                yield call(function, index, item)
            return
        pool = self._start()
        pending = {pool.submit(call, function, i, item): i for i, item in enumerate(items)}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    index = pending.pop(future)
                    try:
                        yield future.result()
                    except BrokenProcessPool as error:
                        self._pool = None  # a broken pool takes no more work
                        yield Outcome(index, error=f"a worker process died: {error}")
        finally:
            for future in pending:
                future.cancel()

    def _submit(self, function: Callable[[Any], Any], index: int, item: Any) -> Any:
        if self.workers == 0:  # runs here, now; the handle is its outcome
            return _Done(call(function, index, item))
        return self._start().submit(call, function, index, item)

    def _wait(self, handles: list[Any]) -> list[tuple[Any, Outcome]]:
        inline = [(h, h.outcome) for h in handles if isinstance(h, _Done)]
        if inline:
            return inline
        done, _ = wait(handles, return_when=FIRST_COMPLETED)
        out = []
        for future in done:
            try:
                out.append((future, future.result()))
            except BrokenProcessPool as error:
                self._pool = None  # a broken pool takes no more work
                out.append((future, Outcome(-1, error=f"a worker process died: {error}")))
        return out

    def _cancel(self, handles: list[Any]) -> None:
        for handle in handles:
            if not isinstance(handle, _Done):
                handle.cancel()

    def _start(self) -> ProcessPoolExecutor:
        """The pool, started on first use with every worker (kept until `close`)."""
        if self._pool is not None:
            return self._pool
        context = multiprocessing.get_context(self.config.start_method)
        with single_threaded_environment():  # inherited by the workers started below
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=context,
                initializer=_watch_parent,
                initargs=(os.getpid(),),
            )
            # Start every worker now, while the environment is set.
            for future in [self._pool.submit(os.getpid) for _ in range(self.workers)]:
                future.result()
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
