"""Reference states: a multi-point search per stage, kept across plans (Alg. 3).

Sec. II-D and II-F of the paper. Every stage from the planned stage on keeps ``P``
reference points ``(x*, a*)`` (an action part only where the stage has an action),
sorted so that point 0 is the best. They are optimised while ignoring the dynamics
constraint: for a stage ``s`` the objective generalises Eq. 12 to a graph,

    L_s(x*_s, a*_s) = R_s(x*_s) − Σ_p eₚᵀ W_o eₚ,   eₚ = x*_{o,0} − F_p(x*_s, a*_s, ...)

over the processes ``p`` that ``s`` feeds (output stage ``o``; the other inputs of a
merge sit at their own best point; ``F`` is the deterministic model, i.e. ``predict``
with zero input covariance). Its gradients are Eq. 13 and 14. `step_gd_ref`
(Alg. 3) updates the stages backwards from the last one, so each stage aims at the
already-updated best point of the stages it feeds.

The value functions of the reference states, the criterion ``ref`` (Eq. 11), are in
`tddp.plugins.planners.gd.value_functions`; `ReferenceCriterion` and
`OneStepReferenceCriterion` import from here too.

``W_s = weight · diag(1/range²)`` with ``range`` the stage's reference box, which makes
the weight independent of the units of the state dimensions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tddp.core.expectation import expand
from tddp.core.faults import blamed
from tddp.core.graph import Graph
from tddp.core.protocols import checked_prediction
from tddp.plugins.planners.gd.value_functions import OneStepReferenceCriterion, ReferenceCriterion

__all__ = [
    "BOX_MARGIN",
    "MIN_BOX_SIDE",
    "OneStepReferenceCriterion",
    "ReferenceCriterion",
    "ReferencePoints",
    "ReferenceSearch",
    "database_samples",
    "step_gd_ref",
]

#: Smallest side of a reference box, and how much an observed box is widened.
MIN_BOX_SIDE = 0.1
BOX_MARGIN = 1.1


@dataclass
class ReferencePoints:
    """The ``P`` points of one stage, best first: states (P, D) and actions (P, A)."""

    states: np.ndarray
    actions: np.ndarray
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _box_from(points: np.ndarray) -> np.ndarray:
    """(D, 2) box around ``points`` (M, D), widened by BOX_MARGIN, sides ≥ MIN_BOX_SIDE."""
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (low + high), 0.5 * (high - low) * BOX_MARGIN
    half = np.maximum(half, 0.5 * MIN_BOX_SIDE)
    return np.stack([centre - half, centre + half], axis=1)


class ReferenceSearch:
    """The reference points of every stage, kept across plans (the planner owns one).

    Args:
        graph: the task's graph.
        points: reference points per stage (``P``, the paper's 6).
        weight: scale of W_rs (W = weight · diag(1/range²)).
        step: the first normalised step of the line search, as a fraction of the box.
        shrink: step ratio between line-search tries.
        tries: line-search step sizes tried per update (all in one batched call).
    """

    def __init__(
        self,
        graph: Graph,
        points: int = 6,
        weight: float = 1.0,
        step: float = 0.05,
        shrink: float = 0.5,
        tries: int = 5,
    ):
        self.graph = graph
        self.count = int(points)
        self.weight = float(weight)
        self.steps = step * shrink ** np.arange(tries)
        self.points: dict[str, ReferencePoints] = {}
        self.boxes: dict[str, np.ndarray] = {}
        self.pinned: dict[str, np.ndarray] = {}
        self.stages: list[str] = []

    # -- what carries over from one plan to the next ----------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """The points and boxes as arrays (keys ``kind|stage|field``), for persistence."""
        out: dict[str, np.ndarray] = {}
        for name, refs in self.points.items():
            out[f"points|{name}|states"] = refs.states
            out[f"points|{name}|actions"] = refs.actions
            out[f"points|{name}|scores"] = refs.scores
        for name, box in self.boxes.items():
            out[f"boxes|{name}|box"] = box
        return out

    def restore(self, state: Mapping[str, np.ndarray]) -> None:
        """Take back what `state` gave; stages the graph does not have are ignored."""
        self.points, self.boxes = {}, {}
        for key, value in state.items():
            kind, name, part = key.split("|")
            if name not in self.graph.stages:
                continue
            value = np.array(value, dtype=float)
            if kind == "boxes":
                self.boxes[name] = value
            else:
                refs = self.points.setdefault(
                    name, ReferencePoints(np.zeros((0, 0)), np.zeros((0, 0)))
                )
                setattr(refs, part, value)

    # -- the box and W -----------------------------------------------------------------
    def grow_boxes(self, observed: Mapping[str, np.ndarray]) -> None:
        """Widen each stage's box to hold ``observed[stage]`` (M, D); declared bounds win."""
        for name, states in observed.items():
            states = np.asarray(states, float).reshape(-1, self.graph.stages[name].dim)
            states = states[np.all(np.isfinite(states), axis=1)]
            if not len(states):
                continue
            box = _box_from(states)
            if name in self.boxes:
                old = self.boxes[name]
                box = np.stack(
                    [np.minimum(old[:, 0], box[:, 0]), np.maximum(old[:, 1], box[:, 1])], axis=1
                )
            declared = self.graph.stages[name].context.state_bounds
            finite = np.all(np.isfinite(declared), axis=1)
            box[finite] = declared[finite]
            self.boxes[name] = box

    def box(self, name: str) -> np.ndarray:
        if name in self.boxes:
            return self.boxes[name]
        declared = self.graph.stages[name].context.state_bounds.copy()
        declared[~np.isfinite(declared[:, 0])] = (-1.0, 1.0)
        return declared

    def weight_matrix(self, name: str) -> np.ndarray:
        """W_rs of a stage: weight · diag(1 / range²) (D, D)."""
        side = np.diff(self.box(name), axis=1)[:, 0]
        return self.weight * np.diag(1.0 / np.maximum(side, MIN_BOX_SIDE) ** 2)

    # -- points ------------------------------------------------------------------------
    def random_points(self, name: str, rng: np.random.Generator, count: int):
        info = self.graph.stages[name]
        box = self.box(name)
        states = rng.uniform(box[:, 0], box[:, 1], size=(count, info.dim))
        bounds = info.action_bounds
        actions = rng.uniform(bounds[:, 0], bounds[:, 1], size=(count, info.action_dim))
        return states, actions

    def prepare(
        self, stages: list[str], pinned: Mapping[str, np.ndarray], rng: np.random.Generator
    ) -> None:
        """Use ``stages`` (the planned stage and those after it); known states are pinned."""
        self.stages = list(stages)
        self.pinned = {s: np.asarray(x, float) for s, x in pinned.items()}
        for name in self.stages:
            if name not in self.points:
                states, actions = self.random_points(name, rng, self.count)
                self.points[name] = ReferencePoints(states, actions, np.full(self.count, -np.inf))
            if name in self.pinned:
                self.points[name].states[:] = self.pinned[name]

    def replace(
        self,
        samples: Mapping[str, list[tuple[np.ndarray, np.ndarray | None]]],
        rng: np.random.Generator,
        database_points: int = 3,
        random_points: int = 1,
    ) -> None:
        """Replace the worst points: the last ``random_points`` by random ones, the
        ``database_points`` before them by ``samples[stage]`` ((x, a) pairs, best first)."""
        for name in self.stages:
            refs = self.points[name]
            info = self.graph.stages[name]
            last = self.count
            if random_points:
                count = min(random_points, last)
                states, actions = self.random_points(name, rng, count)
                refs.states[last - count : last] = states
                refs.actions[last - count : last] = actions
                last -= count
            for x, a in list(samples.get(name, []))[: min(database_points, last)]:
                last -= 1
                refs.states[last] = x
                if info.action_dim:
                    refs.actions[last] = (
                        rng.uniform(info.action_bounds[:, 0], info.action_bounds[:, 1])
                        if a is None
                        else a
                    )
            if name in self.pinned:
                refs.states[:] = self.pinned[name]

    def best(self, name: str, rank: int = 0) -> np.ndarray:
        """x* of the ``rank``-th best point of a stage (D,)."""
        return self.points[name].states[min(rank, self.count - 1)]

    def criterion(
        self, stages: list[str], form: str = "chained", action_stages: list[str] | None = None
    ) -> ReferenceCriterion:
        """The ``ref`` criterion with the best point of each of ``stages``.

        ``form`` ``chained``: Σ E[V_s] over ``stages``, chained back through the models;
        ``one_step``: E[V] at the stages that ``action_stages`` feed directly only,
        with the unchained gradient (`OneStepReferenceCriterion`).
        """
        targets = {s: self.best(s) for s in stages}
        weights = {s: self.weight_matrix(s) for s in stages}
        if form == "one_step":
            return OneStepReferenceCriterion(targets, weights, self.graph, action_stages or [])
        if form != "chained":
            raise ValueError(f"reference form must be 'one_step' or 'chained', not {form!r}")
        return ReferenceCriterion(targets, weights)

    # -- the objective of Eq. 12 and its gradients (Eq. 13, 14) ------------------------
    def _consumers(self, name: str):
        scope = set(self.stages)
        return [p for p in self.graph.consumers[name] if p.output in scope]

    def _process_input(self, process, name: str, states: np.ndarray, actions: np.ndarray):
        """Input vectors (M, D_in) of ``process`` with ``name`` at the given points and
        every other input stage at its best point."""
        best = {other: self.points[other] for other in process.inputs if other != name}
        states_of = {other: refs.states[0] for other, refs in best.items()}
        actions_of = {other: refs.actions[0] for other, refs in best.items()}
        states_of[name], actions_of[name] = states, actions
        return process.assemble(states_of, actions_of, batch=states.shape[0])

    def objective(self, name: str, states: np.ndarray, actions: np.ndarray, gradient: bool = False):
        """L_s at points (M, D), (M, A) -> (M,); with ``gradient``, also ∂L/∂x* (M, D)
        and ∂L/∂a* (M, A) (Eq. 13, 14)."""
        info = self.graph.stages[name]
        count = states.shape[0]
        value = np.zeros(count)
        grad_x, grad_a = np.zeros_like(states), np.zeros_like(actions)
        if info.reward is not None:
            if gradient:
                expansion = expand(info.reward, states)
                value = value + expansion.value
                grad_x = grad_x + expansion.gradient
            else:
                value = value + np.asarray(info.reward.value(states), float).reshape(count)
        for process in self._consumers(name):
            inputs = self._process_input(process, name, states, actions)
            zero = np.zeros((count, inputs.shape[1], inputs.shape[1]))
            ctx = process.context
            with blamed("model", process.model, f"process {ctx.name}"):
                result = process.model.predict(inputs, zero)
                mean, _, jacobian = checked_prediction(result, count, ctx.input_dim, ctx.output_dim)
            error = self.points[process.output].states[0] - mean  # (M, D_out)
            we = error @ self.weight_matrix(process.output)
            value = value - np.einsum("mi,mi->m", error, we)
            if gradient:
                pull = 2.0 * np.einsum("mij,mi->mj", jacobian, we)  # 2 ∂Fᵀ W e
                grad_x = grad_x + pull[:, process.state_slices[name]]
                if name in process.action_slices:
                    grad_a = grad_a + pull[:, process.action_slices[name]]
        return (value, grad_x, grad_a) if gradient else value

    def _update_stage(self, name: str) -> None:
        """One normalised gradient step with a batched line search, then re-sort."""
        info = self.graph.stages[name]
        refs = self.points[name]
        score, grad_x, grad_a = self.objective(name, refs.states, refs.actions, gradient=True)
        free_state = name not in self.pinned
        box = self.box(name)
        x_side = np.diff(box, axis=1)[:, 0]
        a_side = np.diff(info.action_bounds, axis=1)[:, 0]
        # Normalise in box units so that a step means the same in every dimension.
        scaled = np.concatenate([grad_x * x_side * free_state, grad_a * a_side], axis=1)
        norm = np.linalg.norm(scaled, axis=1, keepdims=True)
        direction = np.where(norm > 1e-12, scaled / np.where(norm > 1e-12, norm, 1.0), 0.0)
        dx = direction[:, : info.dim] * x_side
        da = direction[:, info.dim :] * a_side
        tries = self.steps[:, None, None]
        low = box[:, 0] - 0.5 * (BOX_MARGIN - 1.0) * x_side
        high = box[:, 1] + 0.5 * (BOX_MARGIN - 1.0) * x_side
        states = np.clip(refs.states + tries * dx, low, high)  # (T, P, D)
        actions = np.clip(
            refs.actions + tries * da, info.action_bounds[:, 0], info.action_bounds[:, 1]
        )
        total = len(self.steps) * self.count
        flat_states = states.reshape(total, info.dim)
        flat_actions = np.broadcast_to(actions, states.shape[:2] + (info.action_dim,)).reshape(
            total, info.action_dim
        )
        values = self.objective(name, flat_states, flat_actions).reshape(len(self.steps), -1)
        best = np.argmax(values, axis=0)
        better = values[best, np.arange(self.count)] > score
        points = np.arange(self.count)
        refs.states = np.where(better[:, None], states[best, points], refs.states)
        actions = np.broadcast_to(actions, states.shape[:2] + (info.action_dim,))
        refs.actions = np.where(better[:, None], actions[best, points], refs.actions)
        refs.scores = np.where(better, values[best, points], score)
        order = np.argsort(-refs.scores, kind="stable")
        refs.states, refs.actions, refs.scores = (
            refs.states[order],
            refs.actions[order],
            refs.scores[order],
        )

    def rank(self) -> None:
        """Score and sort every stage's points without moving them (last stage first)."""
        for name in reversed(self.stages):
            refs = self.points[name]
            refs.scores = self.objective(name, refs.states, refs.actions)
            order = np.argsort(-refs.scores, kind="stable")
            refs.states, refs.actions, refs.scores = (
                refs.states[order],
                refs.actions[order],
                refs.scores[order],
            )


def step_gd_ref(search: ReferenceSearch) -> None:
    """Alg. 3: update every stage's points backwards from the last stage."""
    for name in reversed(search.stages):
        search._update_stage(name)


def database_samples(
    database,
    graph: Graph,
    stages: list[str],
    episodes: int = 10,
    keep: int = 3,
    min_reward: float | None = None,
):
    """(x, a) of each stage from the ``keep`` best of the ``episodes`` best episodes,
    best first; also every observed state per stage (for the boxes)."""
    samples: dict[str, list] = {s: [] for s in stages}
    observed: dict[str, list] = {s: [] for s in stages}
    if database is None:
        return samples, {}
    for rank, row in enumerate(database.best_episodes(episodes, min_reward=min_reward)):
        for name, obs in database.observations(row.id).items():
            if name not in samples or obs.state is None:
                continue
            state = np.asarray(obs.state, float).reshape(-1)
            if state.shape != (graph.stages[name].dim,):
                continue
            observed[name].append(state)
            action = None
            if obs.action is not None and graph.stages[name].action_dim:
                action = np.asarray(obs.action, float).reshape(-1)
                if action.shape != (graph.stages[name].action_dim,):
                    action = None
            if rank < keep:
                samples[name].append((state, action))
    return samples, {s: np.array(v) for s, v in observed.items() if v}
