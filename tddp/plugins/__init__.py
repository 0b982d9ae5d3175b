"""The standard plugins shipped with tddp; importing this package registers them."""

from tddp.plugins import environments, executors, models, planners, rewards  # noqa: F401
