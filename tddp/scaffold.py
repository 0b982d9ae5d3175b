"""Skeletons written by ``tddp new-task NAME``: a commented task file and a plugin module.

Both are valid as written: ``tddp validate NAME.yaml --plugins NAME_plugins.py`` passes,
and ``tddp learn`` runs them, so a new task starts from something that works.
"""

from __future__ import annotations

import re
from pathlib import Path

from tddp.core.errors import TddpError

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")

TASK = """\
# {name}: a task for tddp, written by `tddp new-task {name}`.
#
#   tddp validate {name}.yaml --plugins {name}_plugins.py
#   tddp plan {name}.yaml --plugins {name}_plugins.py --stage start --state '{{"x": 0.2}}'
#   tddp learn {name}.yaml --plugins {name}_plugins.py -n 20 --db runs/{name}.sqlite
#
# Every field and every plugin option: docs/reference/task-file.md (or `tddp plugins`).
name: {name}
description: A push, then a drift without action, then a reward at the end.

# Stages are the nodes of the graph: a named state, an optional action, an optional
# reward. Dimensions keep the order written here.
stages:
  start:
    state:  {{x: [-1.0, 1.0]}}        # name: [low, high], or null for unbounded
    action: {{push: [-0.5, 0.5]}}     # actions always need bounds
  pushed:
    state:  {{x: null}}               # no action: passed through
  end:
    state:  {{x: null}}
    reward: {{plugin: {name}-near, target: 0.5}}     # from {name}_plugins.py

# Processes are the edges: the states (then the actions) of `from`, in order, map to
# the state of `to` through a model plugin.
processes:
  - from: [start]
    to: pushed
    model: {{plugin: {name}-push, gain: 1.0}}       # from {name}_plugins.py
  - from: [pushed]
    to: end
    model: {{plugin: lwr}}              # learned on-line from the episodes

# J: the expected sum of the rewards after the planned stage (Eq. 1), or ucb (Eq. 2).
evaluation: {{kind: sum}}

# Stochastic DDP (Alg. 1-3); or {{plugin: cma}}, or {{plugin: random}}.
planner: {{plugin: gd}}

# What `tddp learn` acts in. `simulated` runs a truth model per produced stage.
environment:
  plugin: simulated
  truth:
    pushed: {{plugin: {name}-push, gain: 0.8, noise: 1.0e-4}}
    end:    {{plugin: linear, A: [[0.9]], c: [0.05], noise: 1.0e-4}}
"""

PLUGINS = '''\
"""Plugins of the {name} task, written by `tddp new-task {name}`.

Use them with `--plugins {name}_plugins.py` on any tddp command, or ship them in a
package with an entry point (docs/tutorials/3-model-plugin.md). Check a model with
`tddp.testing.check_model`.
"""

import numpy as np
from pydantic import Field

import tddp


@tddp.model("{name}-push")
class Push(tddp.Model):
    """x' = x + gain·push, with a constant process noise; exact Jacobians."""

    class Config(tddp.PluginConfig):
        gain: float = Field(1.0, description="How far one unit of push moves x.")
        noise: float = Field(1e-4, ge=0, description="Variance added by the process.")

    def __init__(self, config, context=None):
        super().__init__(config, context)
        if context is not None and (context.input_dim, context.output_dim) != (2, 1):
            raise ValueError("expects one state and one action in, one state out")

    def predict(self, mean, cov):
        # mean (B, 2) = [x, push]; cov (B, 2, 2); returns mean, cov, Jacobian (B, 1, 2).
        jacobian = np.broadcast_to(np.array([[1.0, self.config.gain]]), (len(mean), 1, 2))
        out_mean = np.einsum("bij,bj->bi", jacobian, mean)
        out_cov = jacobian @ cov @ jacobian.transpose(0, 2, 1) + self.config.noise
        return out_mean, out_cov, jacobian


@tddp.reward("{name}-near")
class Near(tddp.Reward):
    """R = -(x - target)^2 on the first state dimension, with its exact expansion."""

    class Config(tddp.PluginConfig):
        target: float = Field(0.0, description="Where the reward is highest.")

    def value(self, x):
        return -((x[:, 0] - self.config.target) ** 2)

    def expansion(self, x):
        # (value (B,), gradient (B, D), Hessian (B, D, D)): exact E[R] by Eq. 3.
        gradient = np.zeros_like(x)
        gradient[:, 0] = -2.0 * (x[:, 0] - self.config.target)
        hessian = np.zeros(x.shape + x.shape[1:])
        hessian[:, 0, 0] = -2.0
        return self.value(x), gradient, hessian
'''


def new_task(name: str, directory: Path = Path(".")) -> list[Path]:
    """Write ``NAME.yaml`` and ``NAME_plugins.py`` into ``directory``; refuse to overwrite."""
    if not _NAME.match(name):
        raise TddpError(
            f"task name {name!r}: use letters, digits, '-' and '_', starting with a letter"
        )
    paths = [directory / f"{name}.yaml", directory / f"{name}_plugins.py"]
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        raise TddpError(f"{', '.join(existing)} already exist; not overwriting")
    directory.mkdir(parents=True, exist_ok=True)
    paths[0].write_text(TASK.format(name=name))
    paths[1].write_text(PLUGINS.format(name=name))
    return paths
