"""Standard models."""

from tddp.plugins.models import function, linear, lwr  # noqa: F401
