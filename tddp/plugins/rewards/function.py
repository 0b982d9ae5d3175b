"""``function`` rewards: a plain R(x (B, D)) -> (B,), expanded numerically (Eq. 3, 4).

From Python, ``{"plugin": "function", "f": callable}``; from a task file, register the
function with ``@tddp.function_reward("name")`` and use ``name``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field

from tddp.core.protocols import PluginConfig, Reward
from tddp.core.registry import register_function, reward


class FunctionReward(Reward):
    function: Callable | None = None

    class Config(PluginConfig):
        pass

    def __init__(self, config, context=None):
        super().__init__(config, context)
        self.f = getattr(config, "f", None) or type(self).function

    def value(self, x):
        return np.asarray(self.f(x), float).reshape(x.shape[0])


@reward("function")
class CallableReward(FunctionReward):
    """``function``: the callable given in the block (Python only)."""

    class Config(PluginConfig):
        f: Callable[..., Any] = Field(description="R(x (B, D)) -> (B,).")


def function_reward(name: str):
    """Decorator: register ``R(x (B, D)) -> (B,)`` as reward plugin ``name`` (no options)."""

    def wrap(f: Callable) -> Callable:
        f.reward_class = register_function("reward", name, FunctionReward, f)
        return f

    return wrap
