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

Bifurcations: a stage's term T_n is weighted by W_n = Π_f p_f, the probabilities of the
branches on its path (J = Σ_b p_b J_b at every bifurcation). The bifurcation models are
linearised like the processes, p_f(a + δa) ≈ p_f + P_f δa with P_f = ∂p_f/∂(x̄, a) (the
model's Jacobian, zero where p_f is clipped) times the sensitivities of its input. The
quadratic is the exact second-order expansion of Σ_n W_n T_n under these linearisations:

    G = Σ_n [ W_n S_nᵀC_nS_n + w_n g̃_nᵀ + g̃_n w_nᵀ + T_n Σ_{f≠h} W_n/(p_f p_h) P_fᵀP_h ],

with g̃_n = S_nᵀg_n and w_n = ∇W_n = Σ_f W_n/p_f P_fᵀ (the quotients taken as products
of the other factors). What Gauss-Newton drops is T_n·W_n/p_f·∇²p_f, the bifurcation
models' own curvature, as it drops the process models'; the cross terms of p_b·J_b are
kept, so on linear models with linear probabilities the quadratic is J's own. They make
G indefinite where the probabilities move with the actions; the iterations then raise
the regularisation until the step is a maximiser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.evaluation import BatchEvaluation, ExpectedReward, path_factors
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


def probability_sensitivities(
    problem: Problem, result: BatchEvaluation, sens: dict[str, np.ndarray]
) -> dict[tuple[str, int], np.ndarray]:
    """P_f = ∂p_f/∂a (K,) of every branch f = (bifurcating stage, branch index) reached.

    The model's Jacobian (zero where p_f is clipped) times ∂(its input)/∂a: the
    sensitivities of the stage's state and the identity block of its action.
    """
    out = {}
    for name, jacobian in result.rollout.probability_jacobians.items():
        info = problem.graph.branchings[name]
        jacobian = jacobian[0]  # (branches, D_in)
        rows = np.zeros((len(info.branches), problem.dim))
        for stage, where in info.state_slices.items():
            rows += jacobian[:, where] @ sens[stage]
        for stage, where in info.action_slices.items():
            if stage in problem.slices:
                rows[:, problem.slices[stage]] += jacobian[:, where]
        for i in range(len(info.branches)):
            out[(name, i)] = rows[i]
    return out


def _product(probabilities: dict[str, np.ndarray], factors, skip=()) -> float:
    """Π p_f over ``factors`` except those in ``skip``."""
    out = 1.0
    for f in factors:
        if f not in skip:
            out *= float(probabilities[f[0]][0, f[1]])
    return out


def gauss_newton(problem: Problem, actions: np.ndarray) -> Quadratic:
    """The quadratic model of J around ``actions`` (K,): one forward and one reverse pass,
    the sensitivities and the stages' term Hessians (weighted by the branch
    probabilities on their paths, with the probabilities' first-order terms)."""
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
    branch_sens = probability_sensitivities(problem, result, sens) if rollout.probabilities else {}
    for name in rollout.stages:
        stage = problem.graph.stages[name]
        if stage.reward is None:
            continue
        mean, cov = rollout.means[name][0], rollout.covs[name][0]
        c = term_hessian(criterion, stage, mean, cov)
        factors = path_factors(problem.graph, rollout, name) if branch_sens else []
        if not factors:
            hessian += sens[name].T @ c @ sens[name]
            continue
        term, term_gradient, _, _ = criterion.terms(stage, mean[None], cov[None])
        weight = _product(rollout.probabilities, factors)
        hessian += weight * (sens[name].T @ c @ sens[name])
        # ∇W_n: each factor's sensitivity times the product of the others.
        weight_gradient = sum(
            _product(rollout.probabilities, factors, skip=(f,)) * branch_sens[f] for f in factors
        )
        reward_gradient = sens[name].T @ term_gradient[0]
        hessian += np.outer(weight_gradient, reward_gradient)
        hessian += np.outer(reward_gradient, weight_gradient)
        # T_n ∇²W_n under linear probabilities: the pairs of distinct factors.
        for i, f in enumerate(factors):
            for h in factors[i + 1 :]:
                pair = _product(rollout.probabilities, factors, skip=(f, h))
                cross = float(term[0]) * pair * np.outer(branch_sens[f], branch_sens[h])
                hessian += cross + cross.T
    gradient = problem.flat_gradient(result)[0]
    return Quadratic(float(result.value[0]), gradient, 0.5 * (hessian + hessian.T), result)
