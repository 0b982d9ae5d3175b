"""``simulated``: an environment that runs known truth models per process (seeded).

``truth`` maps each produced stage to the model block that really produces it; stages
left out use the task's own model when it is analytic. The truth model's output
covariance is sampled as noise, and ``noise`` adds Gaussian noise (std per stage).
``reset`` draws the root stages uniformly within their bounds (or takes ``initial``).

Skills and bifurcations: a selecting stage's skills wait for ``select(stage, skill)``,
and only the chosen one is produced. A bifurcation's branches are drawn once the stage's
state and action are known, from the probabilities p_b of its truth (``branches``, or the
task's own bifurcation model when it is not learned): with Σ p_b ≤ 1 at most one branch
happens (branch b with probability p_b), with Σ p_b > 1 each happens independently.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from tddp.core import layout
from tddp.core.errors import EpisodeFailure, TddpError, ValidationError
from tddp.core.graph import _build_plugin
from tddp.core.protocols import Environment, PluginConfig
from tddp.core.registry import environment


def _located(task, block, context, where) -> Any:
    """The model a truth or branches block names; its mistakes as located problems
    (file, line and field inside the block), not one dump at the ``environment:`` line."""
    problems: list[str] = []
    model = _build_plugin("model", block, context, where, task.lines, problems)
    if problems:
        raise ValidationError(problems, task.source)
    return model


def psd_sqrt(cov: np.ndarray) -> np.ndarray:
    values, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))


@environment("simulated")
class SimulatedEnvironment(Environment):
    """Runs the processes' truth models in topological order as the stages' inputs arrive."""

    class Config(PluginConfig):
        truth: dict[str, dict[str, Any]] = Field(
            default_factory=dict, description="Produced stage -> model block of the truth."
        )
        noise: dict[str, float | list[float]] = Field(
            default_factory=dict,
            description="Stage -> extra Gaussian noise std (scalar or per dimension).",
        )
        initial: dict[str, dict[str, float]] = Field(
            default_factory=dict,
            description="Root stage -> fixed state (default: uniform within the stage's bounds).",
        )
        branches: dict[str, dict[str, Any]] = Field(
            default_factory=dict,
            description="Bifurcating stage -> model block of the true branch probabilities.",
        )

    def __init__(self, config: Config, task=None):
        super().__init__(config, task)
        if task is None:
            raise TddpError("the simulated environment needs the task")
        graph = self.graph = task.graph
        self.truth = {}
        for stage, block in config.truth.items():
            if stage not in graph.producer:
                raise ValueError(
                    f"truth given for {stage!r}, which no process produces "
                    f"(produced stages: {', '.join(graph.producer)})"
                )
            where = ("environment", "truth", stage)
            self.truth[stage] = _located(task, block, graph.producer[stage].context, where)
        for stage, process in graph.producer.items():
            original = graph.origin[stage]
            if stage not in self.truth and original != stage and original in self.truth:
                self.truth[stage] = self.truth[original]  # a copy of an unrolled loop
            if stage not in self.truth:
                if process.model.learned:
                    raise ValueError(
                        f"stage {stage!r} is produced by a learned model; give "
                        f"its truth under environment.truth.{stage}"
                    )
                self.truth[stage] = process.model
        for stage, state in config.initial.items():
            if stage not in graph.stages or stage in graph.producer:
                raise ValueError(
                    f"initial given for {stage!r}, which is not a root stage (the stages "
                    f"observed at the start: {', '.join(graph.roots)})"
                )
            task.state_vector(stage, state)  # names every missing or unknown dimension
        for stage, std in config.noise.items():
            if stage not in graph.producer:
                raise ValueError(
                    f"noise given for {stage!r}, which no process produces "
                    f"(produced stages: {', '.join(graph.producer) or 'none'})"
                )
            values = np.asarray(std, float).reshape(-1)
            dim = graph.stages[stage].dim
            if values.size not in (1, dim) or isinstance(std, list) and values.size != dim:
                raise ValueError(
                    f"noise of {stage!r}: one std or {dim} (one per dimension), got {values.size}"
                )
            if np.any(values < 0):
                raise ValueError(f"noise of {stage!r}: standard deviations must be >= 0")
        for stage in graph.roots:
            info = graph.stages[stage]
            if stage not in config.initial and np.isnan(info.context.state_bounds).any():
                raise ValueError(
                    f"root stage {stage!r} has unbounded dimensions; give bounds "
                    f"or environment.initial.{stage}"
                )
        bifurcating = [s for s, b in graph.branchings.items() if not b.selection]
        self.branch_truth = {}
        for stage, block in config.branches.items():
            if stage not in bifurcating:
                raise ValueError(
                    f"branches given for {stage!r}, which has no bifurcation "
                    f"(bifurcating stages: {', '.join(bifurcating) or 'none'})"
                )
            where = ("environment", "branches", stage)
            self.branch_truth[stage] = _located(task, block, graph.branchings[stage].context, where)
        for stage in bifurcating:
            original = graph.origin[stage]
            if stage not in self.branch_truth and original in self.branch_truth:
                self.branch_truth[stage] = self.branch_truth[original]
            if stage not in self.branch_truth:
                model = graph.branchings[stage].model
                if getattr(model, "learned", False):
                    raise ValueError(
                        f"the bifurcation at {stage!r} has a learned model; give its true "
                        f"probabilities under environment.branches.{stage}"
                    )
                self.branch_truth[stage] = model
        self.rng = np.random.default_rng(0)
        self.states: dict[str, np.ndarray] = {}
        self.actions: dict[str, np.ndarray] = {}
        self.selected: dict[str, str] = {}
        self.taken: dict[str, set[str]] = {}

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        self.rng = np.random.default_rng(seed)
        self.states, self.actions, self.selected, self.taken = {}, {}, {}, {}
        for stage in self.graph.roots:
            info = self.graph.stages[stage]
            if stage in self.config.initial:
                self.states[stage] = self.task.state_vector(stage, self.config.initial[stage])
            else:
                bounds = info.context.state_bounds
                self.states[stage] = self.rng.uniform(bounds[:, 0], bounds[:, 1])
        return {s: v.copy() for s, v in self.states.items()} | self._advance()

    def step(self, stage: str, action) -> dict[str, np.ndarray]:
        info = self.graph.check_stage(stage)
        if stage not in self.states:
            raise TddpError(
                f"stage {stage!r} has not been observed yet; act on "
                f"{[s for s in self.states if s not in self.actions]}"
            )
        if stage in self.actions:
            raise TddpError(f"stage {stage!r} already acted on in this episode")
        self.actions[stage] = info.check_action(action)
        return self._advance()

    def select(self, stage: str, skill: str) -> dict[str, np.ndarray]:
        info = self.graph.branchings.get(stage)
        if info is None or not info.selection:
            raise TddpError(f"stage {stage!r} selects no skill")
        if stage not in self.states:
            raise TddpError(f"stage {stage!r} has not been observed yet")
        if stage in self.selected:
            raise TddpError(f"stage {stage!r} already selected {self.selected[stage]!r}")
        if skill not in info.branches:
            raise TddpError(f"stage {stage!r} selects one of {list(info.branches)}, got {skill!r}")
        self.selected[stage] = skill
        return self._advance()

    def _happens(self, out: str) -> bool | None:
        """Whether stage ``out`` is produced: True, False, or None (not decided yet)."""
        for name, info in self.graph.branchings.items():
            if out not in info.branches:
                continue
            if info.selection:
                if name not in self.selected:
                    return None
                return self.selected[name] == out
            if name not in self.taken:
                if name not in self.states or (
                    self.graph.stages[name].action_dim and name not in self.actions
                ):
                    return None
                self.taken[name] = self._draw(name, info)
            return out in self.taken[name]
        return True

    def _draw(self, name: str, info) -> set[str]:
        x = layout.assemble(info.state_slices, info.action_slices, self.states, self.actions, 1)
        p, _, _ = self.branch_truth[name].predict(x, np.zeros((1, x.shape[1], x.shape[1])))
        p = np.clip(np.asarray(p, float).reshape(-1), 0.0, 1.0)
        if p.sum() <= 1.0 + 1e-12:
            u = self.rng.random()
            edges = np.cumsum(p)
            index = int(np.searchsorted(edges, u, side="right"))
            return {info.branches[index]} if index < len(p) else set()
        return {b for b, pb in zip(info.branches, p, strict=True) if self.rng.random() < pb}

    def _advance(self) -> dict[str, np.ndarray]:
        new = {}
        for process in self.graph.process_order:
            out = process.output
            if out in self.states:
                continue
            if not self._happens(out):
                continue
            if not all(s in self.states for s in process.inputs):
                continue
            if not all(s in self.actions for s in process.action_slices):
                continue
            x = process.assemble(self.states, self.actions, batch=1)
            dim = x.shape[1]
            mean, cov, _ = self.truth[out].predict(x, np.zeros((1, dim, dim)))
            state = mean[0] + psd_sqrt(cov[0]) @ self.rng.standard_normal(mean.shape[1])
            if out in self.config.noise:
                state = state + np.asarray(
                    self.config.noise[out], float
                ) * self.rng.standard_normal(state.size)
            if not np.all(np.isfinite(state)):
                raise EpisodeFailure(
                    f"the truth model of stage {out!r} gave a non-finite state {state.tolist()}"
                )
            self.states[out] = state
            new[out] = state.copy()
        return new
