"""The learning testbed: a pouring-like two-process chain with rare pushes (issue 28, item 4).

Plugins for ``bench/learning/testbed.yaml`` (loaded with ``--plugins`` or by importing this
module; only ``import tddp``, the public surface):

- environment ``testbed-chain``; reward ``testbed-peak``.

The chain, x0 --a0--> x1 --a1--> x2, reward at x2:

- x0 = {s}: the start, drawn uniformly within x0's bounds ([-0.2, 0.2] in the task).
- x1 = {p}: p = (s + a0)/2 + n1, with a0 = ``move`` in [-1, 1] and n1 ~ N(0, noise²).
- x2 = {d}: d = g(a1) − p + n2 + push, with a1 = ``pour`` in [-1, 1],
  g(a) = a + 0.15·sin(πa) (monotone: g' ≥ 1 − 0.15π > 0) and n2 ~ N(0, noise²).
  ``pour_x_rel`` on pouring plays the part of d.
- The push: with probability ``pushes`` (default 0.07) an episode's x1→x2 transition is
  displaced by ±m, m ~ U[0.5, 1.0], random sign: a gross event that ruins the reward.
- The reward R(d) = 0.35·exp(−(d − d*)²/(2σ²)), d* = g(0.5) = 0.65 and σ = 0.1/√(2 ln 2),
  so that the peak's full width at half maximum is 0.2: a tenth of the action range.

Closed-form optimum. d = d* is reachable from every start (a0 = −s makes p = 0 up to n1,
and a1 = 0.5 gives g(a1) = d*; planning at x1 again after observing p compensates n1, any
a1 with g(a1) = d* + p). What cannot be compensated is n2 and the push. With n2 of
variance η² the best expected clean reward is E[R(d* + n2)] = 0.35·σ/√(σ² + η²), and the
best expected reward with pushes is (1 − p)·that + p·E[R(d* + n2 ± m)], where the second
term is below 1e-10 (``optimum``: 0.3233 with pushes, 0.3476 without, at η = 0.01). The
noise-free reward at the optimal actions is 0.35.

Every random number of an episode comes from ``numpy.random.default_rng([seed, 7])``
drawn in a fixed order at ``reset``: the episode is a function of (its seed, the actions).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

import tddp

PEAK = 0.35
SIGMA = 0.1 / math.sqrt(2.0 * math.log(2.0))
WIGGLE = 0.15
PUSH_SIZE = (0.5, 1.0)


def bend(a):
    """g(a) = a + 0.15·sin(πa): the pour's effect on d, monotone on [-1, 1]."""
    return a + WIGGLE * np.sin(np.pi * a)


TARGET = float(bend(0.5))  # d* = 0.65


def peak(d):
    """R(d) = 0.35·exp(−(d − d*)²/(2σ²))."""
    return PEAK * np.exp(-((np.asarray(d) - TARGET) ** 2) / (2.0 * SIGMA**2))


def optimum(pushes: float, noise: float) -> float:
    """The best expected reward of an episode (closed form, see the module docstring)."""
    variance = SIGMA**2 + noise**2
    clean = PEAK * SIGMA / math.sqrt(variance)
    # E over m ~ U[lo, hi] and n2 of R(d* ± m + n2) = clean · E_m[exp(−m²/(2 variance))].
    lo, hi = PUSH_SIZE
    scale = math.sqrt(2.0 * variance)
    tail = scale * math.sqrt(math.pi) / 2.0 * (math.erfc(lo / scale) - math.erfc(hi / scale))
    return (1.0 - pushes) * clean + pushes * clean * tail / (hi - lo)


@tddp.reward("testbed-peak")
class Peak(tddp.Reward):
    """R(d) = 0.35·exp(−(d − 0.65)²/(2σ²)), FWHM 0.2, with exact gradient and Hessian."""

    def value(self, x):
        return peak(x[:, 0])

    def gradient(self, x):
        r = peak(x[:, 0])
        return (-(x[:, 0] - TARGET) / SIGMA**2 * r)[:, None]

    def hessian(self, x):
        r = peak(x[:, 0])
        u = (x[:, 0] - TARGET) / SIGMA**2
        return ((u**2 - 1.0 / SIGMA**2) * r)[:, None, None]


@tddp.environment("testbed-chain")
class Chain(tddp.Environment):
    """x0 → x1 → x2 of the module docstring, on a task whose stages are x0 {s}, x1 {p}
    and x2 {d}; the start is drawn within x0's bounds, actions are checked against the
    task's bounds."""

    class Config(tddp.PluginConfig):
        pushes: float = Field(0.07, ge=0, le=1, description="Probability of a push per episode.")
        noise: float = Field(0.01, ge=0, le=1, description="Std of n1 and n2.")

    def __init__(self, config, task=None):
        super().__init__(config, task)
        stages = getattr(getattr(task, "graph", None), "stages", {})
        if [n for n in ("x0", "x1", "x2") if n not in stages]:
            raise ValueError("testbed-chain needs a task with stages x0, x1 and x2")
        bounds = stages["x0"].context.state_bounds
        if bounds.shape != (1, 2) or not np.isfinite(bounds).all():
            raise ValueError("testbed-chain: stage x0 must have one bounded state dimension")
        self._start = (float(bounds[0, 0]), float(bounds[0, 1]))

    def reset(self, seed):
        rng = np.random.default_rng([int(seed), 7])
        c = self.config
        self._s = float(rng.uniform(*self._start))
        self._n1, self._n2 = rng.normal(0.0, 1.0, 2) * c.noise
        pushed = bool(rng.uniform() < c.pushes)
        size = rng.uniform(*PUSH_SIZE) * (1.0 if rng.uniform() < 0.5 else -1.0)
        self.pushed = pushed
        self._push = size if pushed else 0.0
        self._p = None
        return {"x0": np.array([self._s])}

    def step(self, stage, action):
        a = float(self.task.check_action(stage, action)[0])
        if stage == "x0":
            self._p = 0.5 * (self._s + a) + self._n1
            return {"x1": np.array([self._p])}
        if stage == "x1" and self._p is not None:
            d = float(bend(a)) - self._p + self._n2 + self._push
            return {"x2": np.array([d])}
        raise tddp.EpisodeFailure(f"testbed-chain: no action expected at stage {stage!r}")
