"""Forward belief propagation, the evaluation J and its gradient over the DAG.

Forward (Eq. 18, 19 per process, topological order): a process's input belief is its
input stages' beliefs concatenated (block-diagonal covariance) with their actions.
Backward (Eq. 9, 10 generalised to the DAG): the Ω of a stage is the derivative of the
criterion's own term at that stage plus, over every process it feeds, the process's
state Jacobianᵀ · Ω of the output; ∂J/∂a is the action Jacobianᵀ · Ω of the output,
summed over the processes the action feeds. Covariances are held fixed (∂S/∂· = 0).

Bifurcations and selections (docs/task-files.md, "Graphs"): a stage's reward term is
weighted by W_s, the product of the probabilities p_b of the branches on its path from
the start, so J = Σ_b p_b J_b at every bifurcation. p_b = clip(F_p(x̄, a), 0, 1) is
evaluated at the input mean; its gradient (zero where clipped) adds
Σ_b (∂J/∂p_b) ∂p_b/∂(x̄, a) to Ω and ∂J/∂a of the bifurcating stage, where ∂J/∂p_b is
the sum over branch b's stages of their term times the other probabilities on their path.
A selection is the case p = one-hot(chosen skill), with the stages of the others skipped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tddp.core import layout
from tddp.core.errors import TddpError
from tddp.core.expectation import Expansion, expand, moments
from tddp.core.faults import blamed
from tddp.core.graph import Graph, StageInfo
from tddp.core.protocols import checked_prediction


@dataclass
class Rollout:
    """Beliefs of every stage from a start stage on, for a batch of B action candidates."""

    start: str
    means: dict[str, np.ndarray]  # stage -> (B, D)
    covs: dict[str, np.ndarray]  # stage -> (B, D, D)
    actions: dict[str, np.ndarray]  # stage -> (B, A)
    jacobians: dict[int, np.ndarray] = field(default_factory=dict)  # process -> (B, Dout, Din)
    processes: list[int] = field(default_factory=list)  # evaluated, in order
    stages: list[str] = field(default_factory=list)  # predicted stages, in order
    # Bifurcating stage -> p (B, branches) and dp/d input (B, branches, D_in), clipped.
    probabilities: dict[str, np.ndarray] = field(default_factory=dict)
    probability_jacobians: dict[str, np.ndarray] = field(default_factory=dict)
    selections: dict[str, str] = field(default_factory=dict)

    @property
    def batch(self) -> int:
        return next(iter(self.means.values())).shape[0]


@dataclass
class BatchEvaluation:
    """J for a batch of candidates, with what it was computed from.

    ``gradient`` maps each action stage to ∂J/∂a (B, A); ``omega`` each stage to ∂J/∂x̄.
    ``expected`` and ``variance`` are E[R] and var[R] per rewarded stage.
    """

    value: np.ndarray
    rollout: Rollout
    expected: dict[str, np.ndarray]
    variance: dict[str, np.ndarray]
    gradient: dict[str, np.ndarray] | None = None
    omega: dict[str, np.ndarray] | None = None


class Criterion:
    """A criterion: the sum over predicted stages of a per-stage term of the belief.

    ``terms(stage, mean (B, D), cov (B, D, D))`` returns ``(value (B,), d value / d mean
    (B, D), E[R] (B,) or None, var[R] (B,) or None)``.
    """

    name = "criterion"

    def terms(self, stage: StageInfo, mean: np.ndarray, cov: np.ndarray):
        raise NotImplementedError


class ExpectedReward(Criterion):
    """``sum``: Σ E[R_n] (Eq. 1); ``ucb``: Σ E[R_n] + f_UCB √var[R_n] (Eq. 2).

    The UCB gradient differentiates √var through b (∂b/∂x̄ = H), with A held fixed,
    which is exact for quadratic rewards.
    """

    def __init__(self, kind: str = "sum", f_ucb: float = 1.0):
        if kind not in ("sum", "ucb"):
            raise TddpError(f"unknown evaluation kind {kind!r}; expected 'sum' or 'ucb'")
        self.kind, self.f_ucb = kind, float(f_ucb)
        self.name = kind

    def terms(self, stage: StageInfo, mean: np.ndarray, cov: np.ndarray):
        if stage.reward is None:
            return None
        expansion: Expansion = expand(stage.reward, mean, cov)
        expected, variance = moments(expansion, cov)
        value, grad = expected, expansion.gradient
        if self.kind == "ucb" and self.f_ucb != 0.0:
            std = np.sqrt(variance)
            value = expected + self.f_ucb * std
            safe = std > 1e-12
            # d√var/dx̄ = (1 / (2√var)) · 2 Hᵀ Σ b = H Σ b / √var   (H symmetric)
            hsb = np.einsum("bij,bjk,bk->bi", expansion.hessian, cov, expansion.gradient)
            grad = grad + self.f_ucb * np.where(
                safe[:, None], hsb / np.where(safe, std, 1.0)[:, None], 0.0
            )
        return value, grad, expected, variance


def _batch_size(arrays) -> int:
    sizes = {a.shape[0] for a in arrays if a.shape[0] != 1}
    if len(sizes) > 1:
        raise TddpError(f"inconsistent batch sizes {sorted(sizes)} in an evaluation")
    return sizes.pop() if sizes else 1


def forward(
    graph: Graph,
    start: str,
    belief: Mapping[str, tuple[np.ndarray, np.ndarray]],
    actions: Mapping[str, np.ndarray],
    selections: Mapping[str, str] | None = None,
) -> Rollout:
    """Propagate beliefs from ``start`` through every stage after it.

    Args:
        belief: known stages -> (mean (B, D) or (D,), cov (B, D, D) or (D, D)); must hold
            ``start`` and every other input of the processes after it.
        actions: stage -> (B, A) or (A,) for every stage whose action feeds those processes.
        selections: selecting stage -> chosen skill, for every selecting stage at or
            after ``start``; the stages of the skills not chosen are not predicted.
    """
    selections = dict(selections or {})
    skipped = graph.check_selections(start, selections)
    means, covs = {}, {}
    for name, (mean, cov) in belief.items():
        info = graph.stages[name]
        mean = np.asarray(mean, float).reshape(-1, info.dim)
        cov = np.asarray(cov, float).reshape(-1, info.dim, info.dim)
        means[name], covs[name] = mean, cov
    acts = {}
    for name, action in actions.items():
        info = graph.check_stage(name)
        if not info.action_dim:
            raise TddpError(f"stage {name!r} has no action, but one was given")
        acts[name] = np.asarray(action, float).reshape(-1, info.action_dim)
    if start not in means:
        raise TddpError(f"the belief must include the start stage {start!r}")
    batch = _batch_size(list(means.values()) + list(acts.values()))
    rollout = Rollout(start, means, covs, acts, selections=selections)
    targets = set(graph.descendants(start)) - skipped
    for process in graph.process_order:
        if process.output not in targets:
            continue
        for name in process.inputs:
            if name not in means:
                raise TddpError(
                    f"process {process.context.name} needs the state of stage {name!r}, "
                    f"which is neither after {start!r} nor given in the belief"
                )
        for name in process.action_slices:
            if name not in acts:
                raise TddpError(
                    f"no action given for stage {name!r} (needed by process {process.context.name})"
                )
        ctx = process.context
        mean_in = process.assemble(means, acts, batch)
        cov_in = process.assemble_covariance(covs, batch)
        with blamed("model", process.model, f"process {ctx.name}"):
            # A None, scalar or wrongly shaped return fails here, in the model's name.
            result = process.model.predict(mean_in, cov_in)
            mean_out, cov_out, jac = checked_prediction(
                result, batch, ctx.input_dim, ctx.output_dim
            )
        means[process.output] = mean_out
        covs[process.output] = cov_out
        rollout.jacobians[process.index] = jac
        rollout.processes.append(process.index)
        rollout.stages.append(process.output)
    _probabilities(graph, rollout, {start} | targets, batch)
    return rollout


def _probabilities(graph: Graph, rollout: Rollout, reached: set[str], batch: int) -> None:
    """p_b and dp_b/d(input) of every bifurcation at or after the start, clipped to [0, 1]."""
    for name, info in graph.branchings.items():
        if name not in reached or info.selection:
            continue
        x = layout.assemble(
            info.state_slices, info.action_slices, rollout.means, rollout.actions, batch
        )
        zero = np.zeros((batch, x.shape[1], x.shape[1]))
        p, _, jac = info.model.predict(x, zero)
        p = np.asarray(p, float).reshape(batch, len(info.branches))
        jac = np.asarray(jac, float).reshape(batch, len(info.branches), x.shape[1])
        inside = (p > 0.0) & (p < 1.0)
        rollout.probabilities[name] = np.clip(p, 0.0, 1.0)
        rollout.probability_jacobians[name] = jac * inside[:, :, None]


def path_factors(graph: Graph, rollout: Rollout, stage: str) -> list[tuple[str, int]]:
    """The (bifurcating stage, branch index) pairs on ``stage``'s path from the start."""
    return [
        (name, i)
        for name, p in rollout.probabilities.items()
        for i, b in enumerate(graph.branchings[name].branches)
        if stage in graph.branchings[name].subtrees[b]
    ]


def _weight(rollout: Rollout, factors, skip=None) -> np.ndarray:
    w = np.ones(rollout.batch)
    for f in factors:
        if f != skip:
            w = w * rollout.probabilities[f[0]][:, f[1]]
    return w


def evaluate(
    graph: Graph, rollout: Rollout, criterion: Criterion, gradient: bool = True
) -> BatchEvaluation:
    """J of a rollout under ``criterion`` (the rewards of the stages after the start)."""
    batch = rollout.batch
    value = np.zeros(batch)
    expected, variance, dterm = {}, {}, {}
    # ∂J/∂p per bifurcating stage (B, branches): each term times its other factors.
    dprob = {name: np.zeros_like(p) for name, p in rollout.probabilities.items()}
    for name in rollout.stages:
        info = graph.stages[name]
        with blamed("reward", info.reward, f"stage {name!r}"):
            result = criterion.terms(info, rollout.means[name], rollout.covs[name])
        if result is None:
            continue
        term, grad, er, var = result
        factors = path_factors(graph, rollout, name)
        weight = _weight(rollout, factors)
        value = value + weight * term
        dterm[name] = weight[:, None] * grad
        for f in factors:
            dprob[f[0]][:, f[1]] += term * _weight(rollout, factors, skip=f)
        if er is not None:
            expected[name], variance[name] = er, var
    out = BatchEvaluation(value, rollout, expected, variance)
    if gradient:
        out.omega, out.gradient = backward(graph, rollout, dterm, dprob)
    return out


def backward(
    graph: Graph,
    rollout: Rollout,
    dterm: Mapping[str, np.ndarray],
    dprob: Mapping[str, np.ndarray] | None = None,
):
    """Ω per stage and ∂J/∂a per action stage, by reverse accumulation (Eq. 9, 10).

    ``dterm`` maps stages to the (probability-weighted) derivative of their own term;
    ``dprob`` bifurcating stages to ∂J/∂p (B, branches), which enters through the
    bifurcation model's Jacobian before the processes are walked back.
    """
    batch = rollout.batch
    omega = {name: np.zeros((batch, graph.stages[name].dim)) for name in rollout.means}
    for name, grad in dterm.items():
        omega[name] = omega[name] + grad
    grads = {name: np.zeros((batch, graph.stages[name].action_dim)) for name in rollout.actions}
    for name, dp in (dprob or {}).items():
        info = graph.branchings[name]
        g_in = np.einsum("bij,bi->bj", rollout.probability_jacobians[name], dp)
        for stage, where in info.state_slices.items():
            omega[stage] = omega[stage] + g_in[:, where]
        for stage, where in info.action_slices.items():
            grads[stage] = grads[stage] + g_in[:, where]
    for index in reversed(rollout.processes):
        process = graph.processes[index]
        g_in = np.einsum("bij,bi->bj", rollout.jacobians[index], omega[process.output])
        for name, where in process.state_slices.items():
            omega[name] = omega[name] + g_in[:, where]
        for name, where in process.action_slices.items():
            grads[name] = grads[name] + g_in[:, where]
    return omega, grads
