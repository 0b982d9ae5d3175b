"""The criterion ``ref``: the value functions of the reference states (Sec. II-D, Eq. 11).

The value function of a stage is ``V_s(x) = −(x*−x)ᵀW(x*−x)``, with x* the stage's best
reference point (`tddp.plugins.planners.gd.references`); under a belief
``E[V_s] = V_s(x̄) − tr(WΣ)`` and ``∂E[V_s]/∂x̄ = 2W(x*−x̄)``. `ReferenceCriterion`
sums it over the predicted stages, so PlanGD can use it as a criterion (``ref``) and the
core's backward pass turns it into ∂/∂a; `OneStepReferenceCriterion` is the paper's
one-step form.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from tddp.core.evaluation import Criterion
from tddp.core.graph import Graph, StageInfo


class ReferenceCriterion(Criterion):
    """``ref``: Σ_s E[V_s] over the predicted stages that have a reference (Eq. 11).

    ``targets`` maps a stage to x* (D,), ``weights`` to W (D, D).
    """

    name = "ref"

    def __init__(self, targets: Mapping[str, np.ndarray], weights: Mapping[str, np.ndarray]):
        self.targets = {s: np.asarray(x, float) for s, x in targets.items()}
        self.weights = {s: np.asarray(w, float) for s, w in weights.items()}

    def terms(self, stage: StageInfo, mean: np.ndarray, cov: np.ndarray):
        if stage.name not in self.targets:
            return None
        weight = self.weights[stage.name]
        error = self.targets[stage.name] - mean  # (B, D)
        we = error @ weight  # W symmetric
        value = -np.einsum("bi,bi->b", error, we) - np.einsum("ij,bji->b", weight, cov)
        return value, 2.0 * we, None, None


class OneStepReferenceCriterion(ReferenceCriterion):
    """``ref`` in the paper's one-step form (Sec. II-D): E[V_{n+1}] at the next stages only.

    The value is Σ E[V_o] over the stages ``o`` that a process fed by one of
    ``action_stages`` outputs. Its gradient is not chained: ∂/∂a_n is
    Σ_p ∂F̃_{A,p}ᵀ 2W(x*_o − x̄_o) over the processes p that a_n feeds, as the paper's
    Ω_n = ∂E[V_{n+1}]/∂x_{n+1} with ∂S_{n+1}/∂a_n = 0; nothing flows back through the
    state Jacobians into earlier stages' actions. The chained form
    (`ReferenceCriterion`) sums E[V_s] over every predicted stage and back-propagates
    through every later model, which is unstable when those models are poorly learned.
    """

    name = "ref"

    def __init__(
        self,
        targets: Mapping[str, np.ndarray],
        weights: Mapping[str, np.ndarray],
        graph: Graph,
        action_stages: list[str],
    ):
        fed = [p for p in graph.processes if set(p.action_slices) & set(action_stages)]
        outputs = {p.output for p in fed}
        super().__init__(
            {s: x for s, x in targets.items() if s in outputs},
            {s: w for s, w in weights.items() if s in outputs},
        )
        self.action_stages = list(action_stages)

    def direct_gradient(self, graph: Graph, rollout) -> dict[str, np.ndarray]:
        """∂/∂a (B, A) per action stage from the terms at the next stages only.

        Args:
            graph: the task's graph.
            rollout: an evaluated `Rollout` (means (B, D), Jacobians (B, D_out, D_in)).
        """
        batch = rollout.batch
        grads = {s: np.zeros((batch, graph.stages[s].action_dim)) for s in rollout.actions}
        for index in rollout.processes:
            process = graph.processes[index]
            output = process.output
            if output not in self.targets or not process.action_slices:
                continue
            # d E[V_o] / d x̄_o = 2W(x* − x̄_o); the covariance is held fixed (∂S/∂a = 0).
            omega = 2.0 * (self.targets[output] - rollout.means[output]) @ self.weights[output]
            for name, where in process.action_slices.items():
                jac = rollout.jacobians[index][:, :, where]  # (B, D_out, A)
                grads[name] = grads[name] + np.einsum("bia,bi->ba", jac, omega)
        return grads
