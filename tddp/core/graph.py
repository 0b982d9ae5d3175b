"""The graph of stages and processes, built and checked from a [`TaskSpec`][tddp.TaskSpec].

Vectors follow the stages' declared order. A process's input vector is its input
stages' states concatenated in the order of ``from``, followed by those stages'
actions in the same order (docs/architecture.md).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
import pydantic

from tddp.core import layout, loops, registry
from tddp.core.errors import GraphError, PluginError, TddpError
from tddp.core.loader import LineMap, Location, pydantic_problems
from tddp.core.protocols import ProcessContext, StageContext
from tddp.core.schema import MAX_DIMENSIONS, Stage, TaskSpec


def _bounds_array(values: dict[str, Any] | None) -> np.ndarray:
    """(D, 2) array of [low, high]; NaN where a dimension is unbounded."""
    if not values:
        return np.zeros((0, 2))
    return np.array(
        [(np.nan, np.nan) if b is None else (float(b[0]), float(b[1])) for b in values.values()],
        dtype=float,
    ).reshape(-1, 2)


@dataclass
class StageInfo:
    name: str
    spec: Stage
    context: StageContext
    action_names: tuple[str, ...]
    action_bounds: np.ndarray  # (A, 2)
    reward: Any = None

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


class Graph:
    """Stages, processes and their order; built by `build_graph`."""

    def __init__(
        self,
        stages: dict[str, StageInfo],
        processes: list[ProcessInfo],
        digraph: nx.DiGraph,
        branchings: dict[str, BranchInfo] | None = None,
        origin: dict[str, str] | None = None,
    ):
        self.stages = stages
        # Each stage's original: itself, or for a copy of an unrolled loop (T#k) T.
        self.origin: dict[str, str] = origin or {name: name for name in stages}
        self.branchings: dict[str, BranchInfo] = branchings or {}
        self.processes = processes
        self.digraph = digraph
        self.order = list(nx.lexicographical_topological_sort(digraph, key=list(stages).index))
        self.producer: dict[str, ProcessInfo] = {p.output: p for p in processes}
        self.consumers: dict[str, list[ProcessInfo]] = {s: [] for s in stages}
        for process in processes:
            for name in process.inputs:
                self.consumers[name].append(process)
        rank = {name: i for i, name in enumerate(self.order)}
        self.process_order = sorted(processes, key=lambda p: rank[p.output])
        self._descendants: dict[str, list[str]] = {}

    @property
    def roots(self) -> list[str]:
        """Stages no process produces: observed at the start of an episode."""
        return [s for s in self.order if s not in self.producer]

    def descendants(self, stage: str) -> list[str]:
        """Stages after ``stage`` (reachable through processes), in topological order."""
        if stage not in self._descendants:
            below = nx.descendants(self.digraph, stage)
            self._descendants[stage] = [s for s in self.order if s in below]
        return self._descendants[stage]

    def action_stages(self, stage: str, selections: Mapping[str, str] | None = None) -> list[str]:
        """``stage`` and the stages after it that have an action: what a plan chooses.

        With ``selections`` ({selecting stage: skill}), the stages of skills not chosen
        are left out.
        """
        skipped = self.unselected(selections or {})
        return [
            s
            for s in [stage, *self.descendants(stage)]
            if self.stages[s].action_dim and s not in skipped
        ]

    def selections_after(self, stage: str) -> list[str]:
        """The selecting stages at or after ``stage``, in topological order."""
        return [
            s
            for s in [stage, *self.descendants(stage)]
            if s in self.branchings and self.branchings[s].selection
        ]

    def check_selections(self, start: str, selections: Mapping[str, str]) -> frozenset[str]:
        """The stages skipped under ``selections``; raises unless every selecting stage
        from ``start`` on that a chosen skill reaches has a selection."""
        skipped = self.unselected(selections)
        missing = [
            s for s in self.selections_after(start) if s not in selections and s not in skipped
        ]
        if missing:
            raise TddpError(
                "no selection given for "
                + ", ".join(f"{s!r} (one of {list(self.branchings[s].branches)})" for s in missing)
            )
        return skipped

    def unselected(self, selections: Mapping[str, str]) -> frozenset[str]:
        """The stages of the skills ``selections`` did not choose."""
        out: set[str] = set()
        for name, chosen in selections.items():
            info = self.branchings.get(name)
            if info is None or not info.selection:
                raise TddpError(f"stage {name!r} selects no skill (it has no 'select')")
            if chosen not in info.branches:
                raise TddpError(
                    f"stage {name!r} selects one of {list(info.branches)}, got {chosen!r}"
                )
            out.update(s for b in info.branches if b != chosen for s in info.subtrees[b])
        return frozenset(out)

    def check_stage(self, stage: str) -> StageInfo:
        if stage not in self.stages:
            close = difflib.get_close_matches(stage, list(self.stages), n=3, cutoff=0.5)
            hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
            raise TddpError(
                f"no stage {stage!r} in this task{hint} (stages: {', '.join(self.stages)})"
            )
        return self.stages[stage]


def _build_plugin(
    kind: str,
    block: dict[str, Any],
    context: Any,
    loc: Location,
    lines: LineMap,
    problems: list[str],
) -> Any:
    try:
        entry, config = registry.config_of(kind, block)
    except PluginError as error:
        problems.append(lines.message(loc + ("plugin",), str(error)))
        return None
    except pydantic.ValidationError as error:
        config = registry.lookup(kind, block["plugin"]).factory.Config
        problems.extend(pydantic_problems(error, lines, loc, model=config))
        return None
    try:
        return entry.factory(config, context)
    except (ValueError, TypeError, TddpError) as error:
        problems.append(lines.message(loc, f"{kind} {block['plugin']!r}: {error}"))
        return None


def _missing_stage(name: str, stages: dict[str, Stage]) -> str:
    close = difflib.get_close_matches(name, list(stages), n=2, cutoff=0.5)
    hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
    return f"stage {name!r} does not exist{hint} (stages: {', '.join(stages)})"


def _cycle_problems(digraph: nx.DiGraph, order: list[str], lines: LineMap) -> list[str]:
    """One message naming the stages on cycles and the stages of one cycle; [] for a DAG.

    Linear in the graph's size: strongly connected components find every stage on some
    cycle, and one cycle is found by a depth-first search (never enumerating cycles, of
    which a dense graph of a dozen stages has millions).
    """
    involved = {
        s
        for component in nx.strongly_connected_components(digraph)
        if len(component) > 1 or digraph.has_edge(*(next(iter(component)),) * 2)
        for s in component
    }
    if not involved:
        return []
    start = min(involved, key=order.index)
    cycle = [u for u, _ in nx.find_cycle(digraph, source=start)]
    shown = " -> ".join([*cycle, cycle[0]])
    names = sorted(involved, key=order.index)
    return [
        lines.message(
            ("processes",),
            f"Circular dependencies exist among the following {len(names)} stage(s): "
            f"{', '.join(names)} (for example {shown}); processes must form a DAG, "
            "unless a loop states its bound: mark the process that leads back to an "
            "earlier stage with visits: N",
        )
    ]


def build_graph(spec: TaskSpec, lines: LineMap | None = None) -> Graph:
    """Check the graph and build every model and reward; raises [`GraphError`][tddp.GraphError]."""
    lines = lines or LineMap()
    problems: list[str] = []
    stage_specs, process_specs, process_origin, stage_origin = loops.unroll(spec, lines, problems)
    if problems:
        raise GraphError(problems, lines.source)
    stages: dict[str, StageInfo] = {}
    for name, stage in stage_specs.items():
        context = StageContext(name, tuple(stage.state), _bounds_array(stage.state))
        stages[name] = StageInfo(
            name, stage, context, tuple(stage.action or ()), _bounds_array(stage.action)
        )

    digraph = nx.DiGraph()
    digraph.add_nodes_from(stage_specs)
    producers: dict[str, int] = {}
    processes: list[ProcessInfo] = []
    for index, process in enumerate(process_specs):
        loc = ("processes", process_origin[index])
        ok = True
        if len(set(process.inputs)) != len(process.inputs):
            problems.append(lines.message(loc + ("from",), "an input stage is listed twice"))
            ok = False
        for j, name in enumerate(process.inputs):
            if name not in stage_specs:
                problems.append(lines.message(loc + ("from", j), _missing_stage(name, stage_specs)))
                ok = False
        if process.output not in stage_specs:
            problems.append(
                lines.message(loc + ("to",), _missing_stage(process.output, stage_specs))
            )
            ok = False
        elif process.output in producers:
            problems.append(
                lines.message(
                    loc + ("to",),
                    f"stage {process.output!r} is produced by two processes "
                    f"(processes[{process_origin[producers[process.output]]}] and "
                    f"processes[{process_origin[index]}]); "
                    "each stage has at most one producing process",
                )
            )
            ok = False
        else:
            producers[process.output] = index
        if not ok:
            continue
        for name in process.inputs:
            digraph.add_edge(name, process.output)
        state_slices, action_slices = layout.slices(
            process.inputs,
            {name: stages[name].dim for name in process.inputs},
            {name: stages[name].action_dim for name in process.inputs},
        )
        state_names = [
            f"{name}.{d}" for name in state_slices for d in stages[name].context.state_names
        ]
        action_names = [f"{name}.{a}" for name in action_slices for a in stages[name].action_names]
        bounds = [stages[name].context.state_bounds for name in state_slices]
        bounds += [stages[name].action_bounds for name in action_slices]
        state_dim = sum(stages[name].dim for name in state_slices)
        offset = state_dim + sum(stages[name].action_dim for name in action_slices)
        if offset > MAX_DIMENSIONS:
            problems.append(
                lines.message(
                    loc + ("from",),
                    f"the process's input has {offset} dimensions (its stages' states and "
                    f"actions); at most {MAX_DIMENSIONS} (see 'Limits' in docs/task-files.md)",
                )
            )
            continue
        out = stages[process.output]
        context = ProcessContext(
            name=f"{'+'.join(process.inputs)}->{process.output}",
            inputs=tuple(process.inputs),
            output=process.output,
            input_names=tuple(state_names + action_names),
            output_names=tuple(f"{process.output}.{d}" for d in out.context.state_names),
            input_bounds=np.concatenate(bounds).reshape(-1, 2),
            output_bounds=out.context.state_bounds,
            state_dim=state_dim,
            action_dim=offset - state_dim,
        )
        processes.append(
            ProcessInfo(
                index,
                tuple(process.inputs),
                process.output,
                context,
                state_slices=state_slices,
                action_slices=action_slices,
            )
        )

    problems.extend(_cycle_problems(digraph, list(stage_specs), lines))
    branchings = {}
    if not problems:
        branchings = _branchings(stage_specs, stage_origin, stages, digraph, lines, problems)

    fed = {name for p in processes for name in p.inputs}
    for name, info in stages.items():
        if info.action_dim and name not in fed:
            problems.append(
                lines.message(
                    ("stages", stage_origin[name], "action"),
                    f"stage {name!r} has an action but feeds no process, so the action "
                    "could never matter; add a process from it or remove the action",
                )
            )

    if problems:
        raise GraphError(list(dict.fromkeys(problems)), lines.source)

    # The copies of an unrolled loop share their original's plugins (one model learns
    # from every visit); the originals come first in both lists.
    for process in processes:
        origin = process_origin[process.index]
        if origin != process.index:
            process.model = processes[origin].model
            continue
        loc = ("processes", origin, "model")
        block = process_specs[process.index].model
        process.model = _build_plugin("model", block, process.context, loc, lines, problems)
    for name, info in branchings.items():
        if not info.selection and stage_origin[name] == name:
            loc = ("stages", name, "bifurcation", "model")
            block = stage_specs[name].bifurcation.model
            info.model = _build_plugin("model", block, info.context, loc, lines, problems)
    for name, info in branchings.items():
        if not info.selection and stage_origin[name] != name:
            info.model = branchings[stage_origin[name]].model
    for name, info in stages.items():
        if stage_origin[name] != name:
            info.reward = stages[stage_origin[name]].reward
        elif info.spec.reward is not None:
            loc = ("stages", name, "reward")
            info.reward = _build_plugin(
                "reward", info.spec.reward, info.context, loc, lines, problems
            )
    if problems:
        raise GraphError(problems, lines.source)
    return Graph(stages, processes, digraph, branchings, stage_origin)


def _branchings(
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
        if stage.select is not None:
            branches, loc = stage.select, (*where, "select")
        elif stage.bifurcation is not None:
            branches, loc = stage.bifurcation.branches, (*where, "bifurcation", "branches")
        else:
            continue
        successors = list(digraph.successors(name))
        ok = True
        for j, branch in enumerate(branches):
            if branch not in successors:
                what = (
                    _missing_stage(branch, stage_specs)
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
            info.context = ProcessContext(
                name=f"{name}->{{{','.join(branches)}}}",
                inputs=(name,),
                output=name,
                input_names=tuple(f"{name}.{d}" for d in st.context.state_names)
                + tuple(f"{name}.{a}" for a in st.action_names),
                output_names=tuple(f"{name}.p_{b}" for b in branches),
                input_bounds=np.concatenate([st.context.state_bounds, st.action_bounds]).reshape(
                    -1, 2
                ),
                output_bounds=np.tile([0.0, 1.0], (len(branches), 1)),
                state_dim=st.dim,
                action_dim=st.action_dim,
            )
        out[name] = info
    return out
