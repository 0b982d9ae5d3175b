"""Standard models."""

from tddp.plugins.models import function, linear  # noqa: F401
from tddp.plugins.models import lwr  # noqa: F401
