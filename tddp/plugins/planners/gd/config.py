"""The options of the ``gd`` planner: one frozen pydantic model the algorithm reads directly.

Every ablation of Sec. IV-A and IV-B is a value here (see docs/planning.md):
Grad/Light ``criteria: [ref, evaluation]``; Grad/Single ``criteria: [evaluation]``;
Grad/NoRef ``references: false``; Grad/NoDBInit ``database_init: false``;
Sum/Grad/NoNoise ``noise: false``; UCB/Grad ``evaluation: {kind: ucb}`` in the task.
"""

from __future__ import annotations

from typing import Literal

import pydantic
from pydantic import Field, field_validator

from tddp.core.errors import PluginError
from tddp.core.protocols import PluginConfig

CriterionName = Literal["ref", "sum", "ucb", "evaluation"]
StepRule = Literal["hybrid", "linesearch", "fixed", "adadelta"]
Sweep = Literal["joint", "sequential"]
ReferenceForm = Literal["one_step", "chained"]
InitScoring = Literal["first", "evaluation"]


class GradientConfig(PluginConfig):
    """Every switch of the gradient planner (the ``gd`` block of a task file).

    Built from a task file, bad values are reported with their file and line by the
    loader; built directly in Python (``GradientConfig(tries=4)``), they raise a
    [`PluginError`][tddp.PluginError] naming each field.
    """

    criteria: tuple[CriterionName, ...] = Field(
        default=("ref", "ref", "evaluation", "evaluation", "evaluation"),
        min_length=1,
        description="Criteria sequence of PlanGD; `evaluation` is the task's own "
        "criterion; must end with an evaluation criterion.",
    )
    references: bool = Field(
        default=True,
        description="Reference states: the `ref` criterion and reference candidates.",
    )
    reference: ReferenceForm = Field(
        default="chained",
        description="Form of the `ref` criterion: chained (Σ E[V_s] over every predicted "
        "stage, ∂/∂a chained back through every later model) or one_step (the paper's "
        "Sec. II-D: E[V] at the stages the planned actions feed directly, ∂/∂a_n through "
        "a_n's own process only).",
    )
    reference_candidates: int = Field(
        default=2,
        ge=0,
        description="Best references used as extra gradient candidates (0 = only ∂J/∂a).",
    )
    points: int = Field(default=6, ge=1, le=10_000, description="Reference points per stage.")
    database_points: int = Field(
        default=3, ge=0, description="Points replaced by database samples before each plan."
    )
    random_points: int = Field(
        default=1, ge=0, description="Points replaced by random ones before each plan."
    )
    reference_rounds: int = Field(default=3, ge=0, description="StepGDRef sweeps per plan.")
    reference_weight: float = Field(
        default=1.0, gt=0, description="Scale of W_rs = weight · diag(1/box range²)."
    )
    reference_step: float = Field(
        default=0.05,
        gt=0,
        description="First StepGDRef step (fraction of the box); halved up to 4 times.",
    )
    database_init: bool = Field(default=True, description="Initial guess from past episodes.")
    init_episodes: int = Field(default=10, ge=0, description="Best episodes read for the guess.")
    init_min_reward: float | None = Field(
        default=None, description="Only episodes with at least this reward."
    )
    init_samples: int = Field(
        default=20,
        ge=1,
        le=100_000,
        description="Random action sequences scored alongside the database ones.",
    )
    init_scoring: InitScoring = Field(
        default="first",
        description="Criterion the initial-guess candidates are scored by: first (the "
        "first PlanGD criterion, `ref` with references, as the authors' code) or "
        "evaluation (the task's criterion, so every ablation starts from the same guess).",
    )
    step_rule: StepRule = Field(
        default="hybrid",
        description="hybrid: AdaDelta for every criterion but the last, which "
        "fine-tunes the best plan with the line search; linesearch: normalised "
        "directions at initial_step·shrink^k, k < tries, one batch; fixed: normalised "
        "step `step`; adadelta.",
    )
    sweep: Sweep = Field(
        default="joint",
        description="joint: every action stage moves at once from one forward and "
        "backward pass, O(N) per sweep; sequential: Alg. 1 as written, stage by stage "
        "backwards with a new evaluation after each, O(N²) per sweep. A plan with one "
        "action stage always takes the sequential sweep (the same stage, visited once).",
    )
    step: float = Field(
        default=0.03, gt=0, description="Fixed step (fraction of the action range)."
    )
    initial_step: float = Field(
        default=0.2, gt=0, description="Largest line-search step (fraction of range)."
    )
    shrink: float = Field(default=0.5, gt=0, lt=1, description="Line-search step ratio.")
    tries: int = Field(default=4, ge=1, le=100, description="Line-search step sizes.")
    extrapolate: bool = Field(
        default=True,
        description="The line search also tries the plan moved by 1, 2 and 4 times "
        "its displacement over the last two sweeps, in the same batch.",
    )
    adadelta_rho: float = Field(default=0.95, gt=0, lt=1)
    adadelta_epsilon: float = Field(default=1e-3, gt=0)
    max_iterations: int = Field(
        default=40, ge=1, description="StepGD sweeps per criterion at most."
    )
    tolerance: float = Field(
        default=1e-5,
        ge=0,
        description="Stop a criterion when a sweep improves it by less than tolerance·(1+|value|).",
    )
    restart_noise: float = Field(
        default=0.2,
        ge=0,
        description="Std (fraction of range) of the restart noise between equal criteria.",
    )
    noise: bool = Field(default=False, description="Exploration noise after planning (Sec. II-G).")
    noise_coefficient: float = Field(
        default=0.005,
        ge=0,
        description="Noise std = min(coefficient·√Σvar[R_n], cap) × action range.",
    )
    noise_cap: float = Field(default=1.0, ge=0)

    def __init__(self, **values):
        # Scripts and benchmarks build this directly; they get tddp's error, not pydantic's.
        try:
            super().__init__(**values)
        except pydantic.ValidationError as error:
            problems = "; ".join(
                f"{'.'.join(map(str, e['loc'])) or '(options)'}: {e['msg']}" for e in error.errors()
            )
            raise PluginError(f"gd planner options: {problems}") from None

    @field_validator("criteria")
    @classmethod
    def _ends_with_evaluation(cls, value):
        if value[-1] == "ref":
            raise ValueError(
                "the last criterion must be an evaluation criterion "
                "('evaluation', 'sum' or 'ucb'), not 'ref'"
            )
        return value

    @property
    def active_criteria(self) -> tuple[str, ...]:
        """The criteria actually run: ``ref`` entries are dropped without references."""
        return tuple(c for c in self.criteria if self.references or c != "ref")
