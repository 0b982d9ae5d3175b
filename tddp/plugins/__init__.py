"""The standard plugins shipped with tddp, registered by name and imported on first use.

Importing this package registers every standard plugin with the core's registry as
``"module:Class"`` (`tddp.core.registry.register_lazy`) without importing its module: the
cma planner pulls in scipy.stats and the lwr model numba, which together took most of
``import tddp``'s 3 s. A plugin's module is imported the first time its class is needed
(building it, validating its options, ``tddp plugins`` listing its description).
"""

from tddp.core.registry import register_lazy

STANDARD = (
    ("model", "function", "tddp.plugins.models.function:CallableModel"),
    ("model", "linear", "tddp.plugins.models.linear:LinearModel"),
    ("model", "lwr", "tddp.plugins.models.lwr:LWRModel"),
    ("model", "nn", "tddp.plugins.models.nn:NNModel"),
    ("reward", "function", "tddp.plugins.rewards.function:CallableReward"),
    ("reward", "linear", "tddp.plugins.rewards.linear:LinearReward"),
    ("reward", "quadratic", "tddp.plugins.rewards.quadratic:QuadraticReward"),
    ("planner", "cma", "tddp.plugins.planners.cma:CMAPlanner"),
    ("planner", "episode_cma", "tddp.plugins.planners.episode_cma:EpisodeCMAPlanner"),
    ("planner", "gd", "tddp.plugins.planners.gd.planner:GradientPlanner"),
    ("planner", "ilqr", "tddp.plugins.planners.ilqr:GaussNewtonPlanner"),
    ("planner", "random", "tddp.plugins.planners.random:RandomPlanner"),
    ("environment", "simulated", "tddp.plugins.environments.simulated:SimulatedEnvironment"),
    ("executor", "dask", "tddp.plugins.executors.dask:DaskExecutor"),
    ("executor", "local", "tddp.plugins.executors.local:LocalExecutor"),
    ("executor", "ray", "tddp.plugins.executors.ray:RayExecutor"),
)
"""(kind, name, ``"module:Class"``) of every standard plugin."""

for _kind, _name, _target in STANDARD:
    register_lazy(_kind, _name, _target)
