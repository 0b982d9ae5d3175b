"""Standard models."""

from tddp.plugins.models import function, linear  # noqa: F401
