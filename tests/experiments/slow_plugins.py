"""Test plugin for interrupted experiments: the simulated environment, sleeping per step."""

import time

from pydantic import Field

import tddp
from tddp.plugins.environments.simulated import SimulatedEnvironment


@tddp.environment("slow-simulated")
class SlowSimulated(SimulatedEnvironment):
    """The simulated environment, sleeping ``delay`` s in every step."""

    class Config(SimulatedEnvironment.Config):
        delay: float = Field(default=0.0, ge=0)

    def step(self, stage, action):
        time.sleep(self.config.delay)
        return super().step(stage, action)
