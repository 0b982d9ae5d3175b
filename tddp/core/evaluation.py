"""Forward belief propagation, the evaluation J and its gradient over the DAG.

Forward (Eq. 18, 19 per process, topological order): a process's input belief is its
input stages' beliefs concatenated (block-diagonal covariance) with their actions.
Backward (Eq. 9, 10 generalised to the DAG): the Ω of a stage is the derivative of the
criterion's own term at that stage plus, over every process it feeds, the process's
state Jacobianᵀ · Ω of the output; ∂J/∂a is the action Jacobianᵀ · Ω of the output,
summed over the processes the action feeds. Covariances are held fixed (∂S/∂· = 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tddp.core.errors import TddpError
from tddp.core.expectation import Expansion, expand, moments
from tddp.core.graph import Graph, StageInfo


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
) -> Rollout:
    """Propagate beliefs from ``start`` through every stage after it.

    Args:
        belief: known stages -> (mean (B, D) or (D,), cov (B, D, D) or (D, D)); must hold
            ``start`` and every other input of the processes after it.
        actions: stage -> (B, A) or (A,) for every stage whose action feeds those processes.
    """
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
    rollout = Rollout(start, means, covs, acts)
    targets = set(graph.descendants(start))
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
        mean_out, cov_out, jac = process.model.predict(mean_in, cov_in)
        means[process.output] = np.asarray(mean_out, float).reshape(batch, ctx.output_dim)
        covs[process.output] = np.asarray(cov_out, float).reshape(
            batch, ctx.output_dim, ctx.output_dim
        )
        rollout.jacobians[process.index] = np.asarray(jac, float).reshape(
            batch, ctx.output_dim, ctx.input_dim
        )
        rollout.processes.append(process.index)
        rollout.stages.append(process.output)
    return rollout


def evaluate(
    graph: Graph, rollout: Rollout, criterion: Criterion, gradient: bool = True
) -> BatchEvaluation:
    """J of a rollout under ``criterion`` (the rewards of the stages after the start)."""
    batch = rollout.batch
    value = np.zeros(batch)
    expected, variance, dterm = {}, {}, {}
    for name in rollout.stages:
        result = criterion.terms(graph.stages[name], rollout.means[name], rollout.covs[name])
        if result is None:
            continue
        term, grad, er, var = result
        value = value + term
        dterm[name] = grad
        if er is not None:
            expected[name], variance[name] = er, var
    out = BatchEvaluation(value, rollout, expected, variance)
    if gradient:
        out.omega, out.gradient = backward(graph, rollout, dterm)
    return out


def backward(graph: Graph, rollout: Rollout, dterm: Mapping[str, np.ndarray]):
    """Ω per stage and ∂J/∂a per action stage, by reverse accumulation (Eq. 9, 10)."""
    batch = rollout.batch
    omega = {name: np.zeros((batch, graph.stages[name].dim)) for name in rollout.means}
    for name, grad in dterm.items():
        omega[name] = omega[name] + grad
    grads = {name: np.zeros((batch, graph.stages[name].action_dim)) for name in rollout.actions}
    for index in reversed(rollout.processes):
        process = graph.processes[index]
        g_in = np.einsum("bij,bi->bj", rollout.jacobians[index], omega[process.output])
        for name, where in process.state_slices.items():
            omega[name] = omega[name] + g_in[:, where]
        for name, where in process.action_slices.items():
            grads[name] = grads[name] + g_in[:, where]
    return omega, grads
