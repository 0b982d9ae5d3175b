"""Standard models."""

from tddp.plugins.models import function, linear, lwr, nn  # noqa: F401
