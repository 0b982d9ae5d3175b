"""Test plugins for the learning loop: a simulated environment that is slow or fails."""

import time

from pydantic import Field

import tddp
from tddp.plugins.environments.simulated import SimulatedEnvironment


@tddp.environment("flaky-simulated")
class FlakySimulated(SimulatedEnvironment):
    """The simulated environment, sleeping ``delay`` s per step and failing some episodes."""

    class Config(SimulatedEnvironment.Config):
        delay: float = Field(default=0.0, description="Seconds to sleep in every step.")
        fail_every: int = Field(default=0, description="Fail episodes whose seed % k == 0.")

    def reset(self, seed):
        self.seed = seed
        return super().reset(seed)

    def step(self, stage, action):
        time.sleep(self.config.delay)
        if self.config.fail_every and self.seed % self.config.fail_every == 0:
            raise tddp.EpisodeFailure(f"simulated breakdown in episode seed {self.seed}")
        return super().step(stage, action)
