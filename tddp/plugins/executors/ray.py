"""``ray``: a Ray cluster's address, or a Ray instance started here."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from pydantic import Field

from tddp.core.errors import TddpError
from tddp.core.registry import executor
from tddp.plugins.executors.base import (
    SINGLE_THREAD,
    Executor,
    Outcome,
    call,
    default_workers,
    missing_extra,
)


def _ray():
    try:
        import ray
    except ImportError:
        raise missing_extra("ray", "ray") from None
    return ray


@executor("ray")
class RayExecutor(Executor):
    """Ray: one task (one CPU) per item, on a cluster's address or a local instance."""

    class Config(Executor.Config):
        address: str | None = Field(
            default=None,
            description="Cluster address ('auto', 'ray://host:10001'); none starts a local "
            "instance (or uses the one this process already started).",
        )
        workers: int | None = Field(
            default=None,
            ge=1,
            le=1024,  # processes started on this machine
            description="CPUs of the local instance (default: the cores).",
        )

    def __init__(self, config: Config, context: Any = None):
        super().__init__(config, context)
        self._started = False
        self._remote = None

    @property
    def workers(self) -> int:
        ray = _ray()
        if ray.is_initialized():
            return max(1, int(ray.cluster_resources().get("CPU", 1)))
        return self.config.workers or default_workers()

    def _connect(self):
        ray = _ray()
        if not ray.is_initialized():
            options: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "runtime_env": {"env_vars": dict(SINGLE_THREAD)},
            }
            if self.config.address is not None:
                options["address"] = self.config.address
            else:
                options["num_cpus"] = self.config.workers or default_workers()
            try:
                ray.init(**options)
            except (OSError, TimeoutError, ValueError) as error:  # ConnectionError is an OSError
                raise TddpError(
                    f"ray: cannot reach the cluster at {self.config.address!r}: {error}"
                ) from None
            self._started = True
        return ray

    def map(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Outcome]:
        items = list(items)
        if not items:
            return
        ray = self._connect()
        remote = ray.remote(num_cpus=1, max_retries=0)(call)
        refs = {remote.remote(function, i, item): i for i, item in enumerate(items)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        yield ray.get(ref)
                    except Exception as error:  # the worker died
                        yield Outcome(refs[ref], error=f"{type(error).__name__}: {error}")
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def _submit(self, function: Callable[[Any], Any], index: int, item: Any) -> Any:
        ray = self._connect()
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=0)(call)
        return self._remote.remote(function, index, item)

    def _wait(self, handles: list[Any]) -> list[tuple[Any, Outcome]]:
        ray = _ray()
        done, _ = ray.wait(handles, num_returns=1)
        out = []
        for ref in done:
            try:
                out.append((ref, ray.get(ref)))
            except Exception as error:  # the worker died
                out.append((ref, Outcome(-1, error=f"{type(error).__name__}: {error}")))
        return out

    def _cancel(self, handles: list[Any]) -> None:
        ray = _ray()
        for ref in handles:
            ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._started:
            _ray().shutdown()
            self._started = False
            self._remote = None
