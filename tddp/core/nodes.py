"""The nodes and edges of the graph: `StageInfo` (a stage, its action bounds and the one
action check) and `ProcessInfo` (a process, its plugin and its input layout), and
`input_layout`, the names and bounds of a process's or a bifurcation's input.

Both are built by `tddp.core.graph.build_graph` and reached through a task's graph
(``task.graph.stages[name]``, ``task.graph.processes``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tddp.core import layout
from tddp.core.errors import TddpError
from tddp.core.protocols import ProcessContext, StageContext
from tddp.core.schema import Stage

ACTION_TOLERANCE = 1e-4
"""How far past a bound an action may lie and still be taken as the bound, as a fraction
of the bound's range ([`Task.check_action`][tddp.Task.check_action], the one action
check of environments): rounding, such as a task file's 1.5708 for π/2 or a planner's
last step, not a different action. Anything further out is refused."""


@dataclass
class StageInfo:
    """One stage of the graph: its definition, state context, action names and bounds
    (A, 2), and its reward plugin (or ``None``)."""

    name: str
    spec: Stage
    context: StageContext
    action_names: tuple[str, ...]
    action_bounds: np.ndarray  # (A, 2)
    reward: Any = None

    def action_vector(self, action: Mapping[str, float] | np.ndarray) -> np.ndarray:
        """``action`` (``{action name: value}`` or a vector) as a vector (A,), its size
        checked; see `check_action` for the bounds."""
        if not self.action_dim:
            raise TddpError(f"stage {self.name!r} has no action")
        if isinstance(action, Mapping):
            missing = [a for a in self.action_names if a not in action]
            extra = [k for k in action if k not in self.action_names]
            if missing or extra:
                raise TddpError(
                    f"action of stage {self.name!r}: expected {list(self.action_names)}"
                    + (f"; missing {missing}" if missing else "")
                    + (f"; unknown {extra}" if extra else "")
                )
            return np.array([float(action[a]) for a in self.action_names])
        vector = np.asarray(action, float).reshape(-1)
        if vector.shape != (self.action_dim,):
            raise TddpError(f"action of stage {self.name!r}: expected {self.action_dim} values")
        return vector

    def check_action(self, action: Any, tol: float = ACTION_TOLERANCE) -> np.ndarray:
        """``action`` as a vector (A,) within the stage's bounds; the one action check of
        environments.

        A value past a bound by at most ``tol`` of the bound's range is taken as the
        bound; one further out, a NaN or a vector of another size is refused with a
        [`TddpError`][tddp.TddpError] that names the stage and the action.
        """
        try:
            vector = np.asarray(action, float).reshape(-1)
        except (TypeError, ValueError):
            raise TddpError(
                f"action of stage {self.name!r}: expected {self.action_dim} number(s) "
                f"({', '.join(self.action_names)}), got {str(action)[:200]}"
            ) from None
        if vector.shape != (self.action_dim,):
            raise TddpError(
                f"action of stage {self.name!r}: expected {self.action_dim} value(s) "
                f"({', '.join(self.action_names)}), got {vector.size}"
            )
        low, high = self.action_bounds[:, 0], self.action_bounds[:, 1]
        slack = tol * (high - low)
        bad = np.flatnonzero(~((vector >= low - slack) & (vector <= high + slack)))  # and NaN
        if bad.size:
            j = int(bad[0])
            raise TddpError(
                f"action of stage {self.name!r}: {self.name}.{self.action_names[j]} = "
                f"{vector[j]:g} is outside its bounds [{low[j]:g}, {high[j]:g}]"
            )
        return np.clip(vector, low, high)

    @property
    def dim(self) -> int:
        return self.context.dim

    @property
    def action_dim(self) -> int:
        return len(self.action_names)


@dataclass
class ProcessInfo:
    index: int
    inputs: tuple[str, ...]
    output: str
    context: ProcessContext
    model: Any = None
    # Where each input stage's state and action sit in the process's input vector.
    state_slices: dict[str, slice] = field(default_factory=dict)
    action_slices: dict[str, slice] = field(default_factory=dict)

    def assemble(
        self,
        states: Mapping[str, np.ndarray],
        actions: Mapping[str, np.ndarray],
        batch: int | None = None,
    ) -> np.ndarray:
        """The input vectors (B, D_in): see `tddp.core.layout.assemble`."""
        return layout.assemble(self.state_slices, self.action_slices, states, actions, batch)

    def assemble_covariance(self, covs: Mapping[str, np.ndarray], batch: int) -> np.ndarray:
        """The block-diagonal input covariance (B, D_in, D_in) of the input stages' beliefs."""
        return layout.assemble_covariance(self.state_slices, self.action_slices, covs, batch)


def input_layout(
    stages: Mapping[str, StageInfo], state_slices: layout.Slices, action_slices: layout.Slices
) -> tuple[tuple[str, ...], np.ndarray]:
    """The names (``stage.dimension``) and bounds (D_in, 2) of an input laid out by
    ``state_slices`` and ``action_slices`` (`tddp.core.layout.lay_out`)."""
    names = layout.lay_out(
        state_slices,
        action_slices,
        {n: [f"{n}.{d}" for d in stages[n].context.state_names] for n in state_slices},
        {n: [f"{n}.{a}" for a in stages[n].action_names] for n in action_slices},
    )
    bounds = layout.lay_out(
        state_slices,
        action_slices,
        {n: stages[n].context.state_bounds for n in state_slices},
        {n: stages[n].action_bounds for n in action_slices},
    )
    return tuple(names), np.array(bounds, dtype=float).reshape(-1, 2)
