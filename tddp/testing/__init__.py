"""Contract checks a plugin author runs on their own plugins (the test suite runs them
over every shipped plugin).

* [`check_model`][tddp.testing.check_model] — shapes, finite outputs, symmetric PSD
  covariances, batch consistency and, where the model says its Jacobian is exact,
  Jacobians against central differences;
* [`check_environment`][tddp.testing.check_environment] — reset/step shapes, finite
  states, the same episode for a seed, clear errors for malformed actions (as
  Gymnasium's environment checker);
* [`check_planner`][tddp.testing.check_planner] — actions for every stage, finite and
  within bounds, a finite predicted J, the same plan for a seed.

Each raises ``AssertionError`` saying what failed and returns a report of what it ran.
"""

from tddp.testing.environment import EnvironmentReport, check_environment
from tddp.testing.model import ModelReport, check_model
from tddp.testing.planner import PlannerReport, check_planner

__all__ = [
    "EnvironmentReport",
    "ModelReport",
    "PlannerReport",
    "check_environment",
    "check_model",
    "check_planner",
]
