"""Standard rewards."""

from tddp.plugins.rewards import function, linear, quadratic  # noqa: F401
