"""Libraries imported on first use, not when tddp is imported.

``networkx`` imports all of its algorithms (about half of ``import tddp``'s time); the
core uses a handful of them, and only when it builds a task's graph. The modules that use
it import it from here: ``from tddp.core.lazy import networkx as nx``.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any


class LazyModule(ModuleType):
    """A module object that imports the module it names on its first attribute access."""

    def __init__(self, name: str):
        super().__init__(name)
        self._module: ModuleType | None = None

    def __getattr__(self, attribute: str) -> Any:
        if attribute.startswith("__"):
            raise AttributeError(attribute)
        if self._module is None:
            self._module = importlib.import_module(self.__name__)
        return getattr(self._module, attribute)


networkx = LazyModule("networkx")
