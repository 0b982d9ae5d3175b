"""Standard planners."""

from tddp.plugins.planners import random  # noqa: F401
