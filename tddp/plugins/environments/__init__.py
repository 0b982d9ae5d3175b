"""Standard environments."""

from tddp.plugins.environments import simulated  # noqa: F401
