"""The contract check of the friction model: shapes, PSD covariances, exact Jacobians.

python examples/tddp-friction/check_friction.py
"""

import numpy as np

import tddp
from tddp.testing import check_model

# Built by name, as a task file would: the entry point is loaded on this first lookup.
model = tddp.make("model", {"plugin": "friction", "mu": 0.3})
inputs = np.random.default_rng(0).uniform([0.0, -3.0], [1.0, 3.0], size=(16, 2))
report = check_model(model, inputs)
print(f"friction: {len(report.checks)} checks passed; Jacobian error {report.jacobian_error:.1e}")
assert report.jacobian_compared
