"""``dask``: the workers of a ``distributed`` scheduler, or of a LocalCluster started here.

Give ``address`` to run on an existing cluster (for example one from dask-jobqueue on a
batch system); tddp and the task's plugins must be installed where its workers run.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from pydantic import Field

from tddp.core.errors import TddpError
from tddp.core.registry import executor
from tddp.plugins.executors.base import (
    Executor,
    Outcome,
    call,
    default_workers,
    missing_extra,
    single_threaded_environment,
)

CONNECT_TIMEOUT = 5.0
"""Default seconds to wait for a scheduler's address (``connect_timeout``); distributed's
own default is 30 s, and a dead address would hold the command that long."""


def _distributed():
    try:
        import distributed
    except ImportError:
        raise missing_extra("dask.distributed", "dask") from None
    return distributed


@executor("dask")
class DaskExecutor(Executor):
    """Dask distributed: a scheduler's address, or a LocalCluster of worker processes."""

    class Config(Executor.Config):
        address: str | None = Field(
            default=None,
            description="Scheduler address (tcp://host:8786); none starts a LocalCluster.",
        )
        connect_timeout: float = Field(
            default=CONNECT_TIMEOUT,
            gt=0,
            le=3600,
            description="Seconds to wait for the scheduler at address before giving up.",
        )
        workers: int | None = Field(
            default=None,
            ge=1,
            le=1024,  # processes started on this machine
            description="Worker processes of the LocalCluster (default: the cores); "
            "with an address, the cluster's own workers are used.",
        )

    def __init__(self, config: Config, context: Any = None):
        super().__init__(config, context)
        self._client = None
        self._cluster = None

    @property
    def workers(self) -> int:
        if self._client is not None:
            return max(1, sum(self._client.nthreads().values()))
        return self.config.workers or default_workers()

    def _connect(self):
        if self._client is not None:
            return self._client
        distributed = _distributed()
        if self.config.address is not None:
            try:
                self._client = distributed.Client(
                    self.config.address, timeout=self.config.connect_timeout
                )
            except (OSError, TimeoutError, ValueError) as error:
                raise TddpError(
                    f"dask: cannot reach the scheduler at {self.config.address!r} within "
                    f"{self.config.connect_timeout:g} s (connect_timeout): {error}"
                ) from None
        else:
            with single_threaded_environment():
                self._cluster = distributed.LocalCluster(
                    n_workers=self.config.workers or default_workers(),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            self._client = distributed.Client(self._cluster)
        return self._client

    def map(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        items = list(items)
        if not items:
            return
        distributed = _distributed()
        client = self._connect()
        run = uuid.uuid4().hex[:8]
        futures = [
            client.submit(call, function, i, item, key=f"tddp-{run}-{i}", pure=False)
            for i, item in enumerate(items)
        ]
        index_of = {future.key: i for i, future in enumerate(futures)}
        try:
            for future in distributed.as_completed(futures):
                try:
                    yield future.result()
                except Exception as error:  # the worker was lost, or the result could not move
                    yield Outcome(index_of[future.key], error=f"{type(error).__name__}: {error}")
        finally:
            for future in futures:
                future.cancel()

    def _submit(self, function: Callable[[Any], Any], index: int, item: Any) -> Any:
        client = self._connect()
        key = f"tddp-{uuid.uuid4().hex[:12]}-{index}"
        return client.submit(call, function, index, item, key=key, pure=False)

    def _wait(self, handles: list[Any]) -> list[tuple[Any, Outcome]]:
        distributed = _distributed()
        done, _ = distributed.wait(handles, return_when="FIRST_COMPLETED")
        out = []
        for future in done:
            try:
                out.append((future, future.result()))
            except Exception as error:  # the worker was lost, or the result could not move
                out.append((future, Outcome(-1, error=f"{type(error).__name__}: {error}")))
        return out

    def _cancel(self, handles: list[Any]) -> None:
        for future in handles:
            future.cancel()

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None
