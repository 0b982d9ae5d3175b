"""Standard planners."""

from tddp.plugins.planners import cma, gd, random  # noqa: F401
