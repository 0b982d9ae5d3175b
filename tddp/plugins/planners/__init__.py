"""Standard planners."""

from tddp.plugins.planners import cma, episode_cma, gd, ilqr, random  # noqa: F401
