"""The gradient planner ``gd`` (Sec. II of the paper), one module per part of the algorithm.

* ``config`` — `GradientConfig`, every option and ablation switch;
* ``references`` — reference states and StepGDRef (Alg. 3, Eq. 11–14);
* ``step`` — StepGD (Alg. 1), the sequential sweep;
* ``joint`` — StepGD's joint sweep, every action stage at once;
* ``plan`` — PlanGD (Alg. 2) and the initial guess;
* ``actions`` — choosing a stage's actions: the paper's complete action selection
  (Sec. II-G);
* ``planner`` — the registered plugin.
"""

from tddp.plugins.planners.gd.config import GradientConfig
from tddp.plugins.planners.gd.planner import GradientPlanner

__all__ = ["GradientConfig", "GradientPlanner"]
