"""Standard planners."""

from tddp.plugins.planners import cma, episode_cma, gd, random  # noqa: F401
