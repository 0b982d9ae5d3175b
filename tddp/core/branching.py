"""Alternative successors of a stage: bifurcations and selections (Sec. 6 of the design).

A *bifurcation* takes each of its branches with a probability a model predicts from the
stage's state and action; a *selection* is a discrete action that chooses one branch (a
skill). `build_branchings` checks a task's ``select`` and ``bifurcation`` blocks against
the graph's processes; `unselected` gives the stages a choice of skills leaves out and
`not_taken` the stages an episode need not observe. The choices a plan enumerates are
`tddp.core.graph.Graph.selection_choices`; the branches an episode took,
`tddp.core.episode.bifurcation_outcomes`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tddp.core import layout
from tddp.core.errors import TddpError
from tddp.core.graph_checks import missing_stage
from tddp.core.lazy import networkx as nx
from tddp.core.loader import LineMap
from tddp.core.nodes import StageInfo, input_layout
from tddp.core.protocols import ProcessContext
from tddp.core.schema import Stage

MAX_SELECTIONS = 256
"""Most assignments of skills a plan enumerates (each is planned in full)."""


@dataclass
class BranchInfo:
    """Alternative successors of one stage: a bifurcation (``model`` set) or a selection.

    A bifurcation takes branch b with probability p_b = clip(F_p(x, a), 0, 1), the model's
    input laid out as a process from ``stage``; a selection takes the chosen skill with
    probability 1 and the others with 0. ``subtrees[b]`` is branch b's stage and every
    stage after it: the stages whose rewards p_b weights.
    """

    stage: str
    branches: tuple[str, ...]
    subtrees: dict[str, frozenset[str]]
    context: ProcessContext | None = None
    model: Any = None
    state_slices: dict[str, slice] = field(default_factory=dict)
    action_slices: dict[str, slice] = field(default_factory=dict)

    @property
    def selection(self) -> bool:
        return self.context is None


def unselected(
    branchings: Mapping[str, BranchInfo], selections: Mapping[str, str]
) -> frozenset[str]:
    """The stages of the skills ``selections`` ({selecting stage: skill}) did not choose."""
    out: set[str] = set()
    for name, chosen in selections.items():
        info = branchings.get(name)
        if info is None or not info.selection:
            raise TddpError(f"stage {name!r} selects no skill (it has no 'select')")
        if chosen not in info.branches:
            raise TddpError(f"stage {name!r} selects one of {list(info.branches)}, got {chosen!r}")
        out.update(s for b in info.branches if b != chosen for s in info.subtrees[b])
    return frozenset(out)


def not_taken(
    branchings: Mapping[str, BranchInfo],
    states: Mapping[str, np.ndarray],
    selected: Mapping[str, str],
) -> set[str]:
    """Stages an episode need not observe: those of skills not chosen and of branches
    that did not happen."""
    out: set[str] = set()
    for name, info in branchings.items():
        if name not in states:
            continue
        for branch in info.branches:
            chosen = selected.get(name) == branch if info.selection else branch in states
            if not chosen:
                out |= info.subtrees[branch]
    return out


def build_branchings(
    stage_specs: dict[str, Stage],
    stage_origin: dict[str, str],
    stages: dict[str, StageInfo],
    digraph: nx.DiGraph,
    lines: LineMap,
    problems: list[str],
) -> dict[str, BranchInfo]:
    """The bifurcations and selections of the stages, checked against the processes."""
    out: dict[str, BranchInfo] = {}
    for name, stage in stage_specs.items():
        where = ("stages", stage_origin[name])
        successors = list(digraph.successors(name))  # in the order of the processes
        if isinstance(stage.select, int):
            loc = (*where, "select")
            if stage.select != len(successors):
                problems.append(
                    lines.message(
                        loc,
                        f"select: {stage.select} choices, but {name!r} has "
                        f"{len(successors)} successors ({', '.join(successors) or 'none'}); "
                        "a count selects among all of them, in the order of their "
                        "processes: give their number or list the skills",
                    )
                )
                continue
            branches = successors
        elif stage.select is not None:
            branches, loc = stage.select, (*where, "select")
        elif stage.bifurcation is not None:
            branches, loc = stage.bifurcation.branches, (*where, "bifurcation", "branches")
        else:
            continue
        ok = True
        for j, branch in enumerate(branches):
            if branch not in successors:
                what = (
                    missing_stage(branch, stage_specs)
                    if branch not in stage_specs
                    else f"stage {branch!r} is not produced by a process from {name!r}"
                )
                problems.append(
                    lines.message(
                        loc + (j,),
                        f"unknown successor: {what} (successors of {name!r}: "
                        f"{', '.join(successors) or 'none'})",
                    )
                )
                ok = False
        if not ok:
            continue
        subtrees = {b: frozenset({b, *nx.descendants(digraph, b)}) for b in branches}
        for i, a in enumerate(branches):
            for b in branches[i + 1 :]:
                shared = subtrees[a] & subtrees[b]
                if shared:
                    problems.append(
                        lines.message(
                            loc,
                            f"branches {a!r} and {b!r} of {name!r} both lead to "
                            f"{', '.join(sorted(shared))}; a stage can follow one branch only",
                        )
                    )
                    ok = False
        if not ok:
            continue
        info = BranchInfo(name, tuple(branches), subtrees)
        if stage.bifurcation is not None:
            state_slices, action_slices = layout.slices(
                [name], {name: stages[name].dim}, {name: stages[name].action_dim}
            )
            st = stages[name]
            info.state_slices, info.action_slices = state_slices, action_slices
            input_names, input_bounds = input_layout(stages, state_slices, action_slices)
            info.context = ProcessContext(
                name=f"{name}->{{{','.join(branches)}}}",
                inputs=(name,),
                output=name,
                input_names=input_names,
                output_names=tuple(f"{name}.p_{b}" for b in branches),
                input_bounds=input_bounds,
                output_bounds=np.tile([0.0, 1.0], (len(branches), 1)),
                state_dim=st.dim,
                action_dim=st.action_dim,
            )
        out[name] = info
    return out
