"""The Gauss-Newton quadratic of the expected criterion J over the stage graph.

Around a plan ``a`` (K,), the processes are linearised with the models' own Jacobians
(one forward pass of the core): a change δa moves every predicted mean by
δx̄_n = S_n δa, where the sensitivities S_n (D_n, K) follow the graph in topological
order, S_out = F_x S_in + F_a E_a, summed over a process's input stages (merges) and
shared by every process a stage feeds (branches). Each rewarded stage contributes its
criterion term's gradient g_n and Hessian C_n with respect to its mean, so

    J(a + δa) ≈ J(a) + gᵀδa + ½ δaᵀ G δa,   g = Σ_n S_nᵀ g_n,   G = Σ_n S_nᵀ C_n S_n.

g is the core's reverse pass (Eq. 9, 10). As in the core, covariances are held fixed
(∂Σ/∂· = 0) and no model Hessian is used (Gauss-Newton). The term Hessians C_n:

* ``sum``: the reward's Hessian H at the mean — the second derivative of
  E[R] = R(x̄) + tr(AΣ) (Eq. 3) with A held fixed, exact for quadratic rewards;
* ``ucb``: that plus f_UCB·∇²√var[R] with var[R] = 2tr(AΣAΣ) + bᵀΣb (Eq. 4), A fixed and
  b(x̄ + δ) = b + Hδ:  ∇²√var = HΣH/√var − (HΣb)(HΣb)ᵀ/var^{3/2}.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.evaluation import BatchEvaluation, ExpectedReward
from tddp.core.expectation import expand, moments
from tddp.core.task import Problem

#: Below this standard deviation the UCB term is taken as flat (as the core's gradient).
MIN_STD = 1e-12


@dataclass
class Quadratic:
    """J, its gradient g (K,) and Gauss-Newton Hessian G (K, K) at one plan."""

    value: float
    gradient: np.ndarray
    hessian: np.ndarray
    result: BatchEvaluation


def sensitivities(problem: Problem, result: BatchEvaluation) -> dict[str, np.ndarray]:
    """∂x̄_n/∂a (D_n, K) of every predicted stage, from the rollout's Jacobians.

    Known stages (the belief) do not move with the actions (S = 0).
    """
    graph, rollout = problem.graph, result.rollout
    sens = {name: np.zeros((graph.stages[name].dim, problem.dim)) for name in rollout.means}
    for index in rollout.processes:
        process = graph.processes[index]
        jacobian = rollout.jacobians[index][0]  # (D_out, D_in)
        out = np.zeros((process.context.output_dim, problem.dim))
        for name, where in process.state_slices.items():
            out += jacobian[:, where] @ sens[name]
        for name, where in process.action_slices.items():
            # ∂(input action)/∂a is an identity block at the stage's place in the plan.
            out[:, problem.slices[name]] += jacobian[:, where]
        sens[process.output] = out
    return sens


def term_hessian(criterion: ExpectedReward, stage, mean: np.ndarray, cov: np.ndarray):
    """C_n (D, D): second derivative of the criterion's term at one stage (mean (D,))."""
    expansion = expand(stage.reward, mean[None], cov[None])
    hessian = expansion.hessian[0]
    if criterion.kind == "ucb" and criterion.f_ucb != 0.0:
        _, variance = moments(expansion, cov[None])
        std = float(np.sqrt(variance[0]))
        if std > MIN_STD:
            h_sigma = hessian @ cov
            hsb = h_sigma @ expansion.gradient[0]
            hessian = hessian + criterion.f_ucb * (
                h_sigma @ hessian / std - np.outer(hsb, hsb) / std**3
            )
    return 0.5 * (hessian + hessian.T)


def gauss_newton(problem: Problem, actions: np.ndarray) -> Quadratic:
    """The quadratic model of J around ``actions`` (K,): one forward and one reverse pass,
    the sensitivities and the stages' term Hessians."""
    criterion = problem.criterion
    if not isinstance(criterion, ExpectedReward):
        raise TddpError(
            f"the ilqr planner expands the expected-reward criteria 'sum' and 'ucb'; "
            f"this problem's criterion is {getattr(criterion, 'name', criterion)!r}"
        )
    result = problem.evaluate(np.asarray(actions, float)[None], criterion)
    sens = sensitivities(problem, result)
    hessian = np.zeros((problem.dim, problem.dim))
    rollout = result.rollout
    for name in rollout.stages:
        stage = problem.graph.stages[name]
        if stage.reward is None:
            continue
        c = term_hessian(criterion, stage, rollout.means[name][0], rollout.covs[name][0])
        hessian += sens[name].T @ c @ sens[name]
    gradient = problem.flat_gradient(result)[0]
    return Quadratic(float(result.value[0]), gradient, 0.5 * (hessian + hessian.T), result)
