"""The graph of stages and processes, built and checked from a [`TaskSpec`][tddp.TaskSpec].

Vectors follow the stages' declared order. A process's input vector is its input
stages' states concatenated in the order of ``from``, followed by those stages'
actions in the same order (`tddp.core.layout`). `build_graph` runs named steps: loops
unrolled (`tddp.core.loop_unrolling`), the stages, the processes with their input
layouts, cycles and branchings (`tddp.core.branching`), actions that feed nothing, and
last the plugins (models, rewards, bifurcation models). The nodes, `StageInfo` and
`ProcessInfo`, are in `tddp.core.nodes`.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

import numpy as np
import pydantic

from tddp.core import branching, layout, loop_unrolling, registry
from tddp.core.branching import MAX_SELECTIONS, BranchInfo
from tddp.core.errors import GraphError, PluginError, TddpError
from tddp.core.graph_checks import cycle_problems, missing_stage
from tddp.core.lazy import networkx as nx
from tddp.core.loader import LineMap, Location, pydantic_problems
from tddp.core.nodes import ACTION_TOLERANCE, ProcessInfo, StageInfo, input_layout
from tddp.core.protocols import ProcessContext, StageContext
from tddp.core.schema import MAX_DIMENSIONS, Process, Stage, TaskSpec

__all__ = ["ACTION_TOLERANCE", "Graph", "ProcessInfo", "StageInfo", "build_graph"]


def _bounds_array(values: dict[str, Any] | None) -> np.ndarray:
    """(D, 2) array of [low, high]; NaN where a dimension is unbounded."""
    if not values:
        return np.zeros((0, 2))
    return np.array(
        [(np.nan, np.nan) if b is None else (float(b[0]), float(b[1])) for b in values.values()],
        dtype=float,
    ).reshape(-1, 2)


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
        return branching.unselected(self.branchings, selections)

    def selection_choices(self, stage: str) -> list[dict[str, str]]:
        """Every distinct assignment of skills to the selecting stages from ``stage`` on.

        A selecting stage inside a skill that was not chosen does not matter and is left
        out, so nested selections count once per reachable combination. Raises
        [`TddpError`][tddp.TddpError] beyond `tddp.core.branching.MAX_SELECTIONS`.
        """
        choices: list[dict[str, str]] = [{}]
        for name in self.selections_after(stage):
            grown = []
            for choice in choices:
                if name in self.unselected(choice):
                    grown.append(choice)
                    continue
                grown.extend({**choice, name: b} for b in self.branchings[name].branches)
                if len(grown) > MAX_SELECTIONS:
                    raise TddpError(
                        f"planning from {stage!r} enumerates more than {MAX_SELECTIONS} "
                        "assignments of skills to the selecting stages "
                        f"{self.selections_after(stage)}; plan from a later stage "
                        "or merge selections"
                    )
            choices = grown
        return choices

    def not_taken(self, states: Mapping[str, np.ndarray], selected: Mapping[str, str]) -> set[str]:
        """Stages an episode need not observe: those of skills not chosen and of branches
        that did not happen."""
        return branching.not_taken(self.branchings, states, selected)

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


def build_graph(spec: TaskSpec, lines: LineMap | None = None) -> Graph:
    """Check the graph and build every model and reward; raises [`GraphError`][tddp.GraphError]."""
    lines = lines or LineMap()
    problems: list[str] = []
    unrolled = loop_unrolling.unroll(spec, lines, problems)
    stage_specs, process_specs, process_origin, stage_origin = unrolled
    if problems:
        raise GraphError(problems, lines.source)
    stages = _stages(stage_specs)
    digraph = nx.DiGraph()
    digraph.add_nodes_from(stage_specs)
    processes = _processes(process_specs, process_origin, stages, digraph, lines, problems)
    problems.extend(cycle_problems(digraph, list(stage_specs), lines))
    branchings = {}
    if not problems:
        branchings = branching.build_branchings(
            stage_specs, stage_origin, stages, digraph, lines, problems
        )
    problems.extend(_idle_actions(stages, processes, stage_origin, lines))
    if problems:
        raise GraphError(list(dict.fromkeys(problems)), lines.source)
    _build_plugins(
        stages, processes, branchings, process_specs, process_origin, stage_origin, lines, problems
    )
    if problems:
        raise GraphError(problems, lines.source)
    return Graph(stages, processes, digraph, branchings, stage_origin)


def _stages(stage_specs: Mapping[str, Stage]) -> dict[str, StageInfo]:
    """Each stage's `StageInfo`: its state context, action names and bounds."""
    stages = {}
    for name, stage in stage_specs.items():
        context = StageContext(name, tuple(stage.state), _bounds_array(stage.state))
        stages[name] = StageInfo(
            name, stage, context, tuple(stage.action or ()), _bounds_array(stage.action)
        )
    return stages


def _processes(
    process_specs: list[Process],
    process_origin: list[int],
    stages: Mapping[str, StageInfo],
    digraph: nx.DiGraph,
    lines: LineMap,
    problems: list[str],
) -> list[ProcessInfo]:
    """The processes whose stages exist and whose output no other process produces, with
    their edges added to ``digraph`` and their input layouts; the rest as problems."""
    producers: dict[str, int] = {}
    processes: list[ProcessInfo] = []
    for index, process in enumerate(process_specs):
        loc = ("processes", process_origin[index])
        found = _process_problems(process, index, process_origin, stages, producers, lines)
        if process.output in stages and process.output not in producers:
            producers[process.output] = index  # even when its inputs are wrong
        if found:
            problems.extend(found)
            continue
        for name in process.inputs:
            digraph.add_edge(name, process.output)
        info = _process_info(index, process, stages, loc, lines, problems)
        if info is not None:
            processes.append(info)
    return processes


def _process_problems(
    process: Process,
    index: int,
    process_origin: list[int],
    stages: Mapping[str, StageInfo],
    producers: Mapping[str, int],
    lines: LineMap,
) -> list[str]:
    """What is wrong with a process's ``from`` and ``to``: a repeated or unknown input,
    an unknown output, or an output another process already produces."""
    loc = ("processes", process_origin[index])
    out = []
    if len(set(process.inputs)) != len(process.inputs):
        out.append(lines.message(loc + ("from",), "an input stage is listed twice"))
    for j, name in enumerate(process.inputs):
        if name not in stages:
            out.append(lines.message(loc + ("from", j), missing_stage(name, stages)))
    if process.output not in stages:
        out.append(lines.message(loc + ("to",), missing_stage(process.output, stages)))
    elif process.output in producers:
        out.append(
            lines.message(
                loc + ("to",),
                f"stage {process.output!r} is produced by two processes "
                f"(processes[{process_origin[producers[process.output]]}] and "
                f"processes[{process_origin[index]}]); "
                "each stage has at most one producing process",
            )
        )
    return out


def _process_info(
    index: int,
    process: Process,
    stages: Mapping[str, StageInfo],
    loc: Location,
    lines: LineMap,
    problems: list[str],
) -> ProcessInfo | None:
    """A process's input layout and `ProcessContext`; ``None`` (and a problem) when its
    input has more than `MAX_DIMENSIONS` dimensions."""
    state_slices, action_slices = layout.slices(
        process.inputs,
        {name: stages[name].dim for name in process.inputs},
        {name: stages[name].action_dim for name in process.inputs},
    )
    input_names, input_bounds = input_layout(stages, state_slices, action_slices)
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
        return None
    out = stages[process.output]
    context = ProcessContext(
        name=f"{'+'.join(process.inputs)}->{process.output}",
        inputs=tuple(process.inputs),
        output=process.output,
        input_names=input_names,
        output_names=tuple(f"{process.output}.{d}" for d in out.context.state_names),
        input_bounds=input_bounds,
        output_bounds=out.context.state_bounds,
        state_dim=state_dim,
        action_dim=offset - state_dim,
    )
    return ProcessInfo(
        index,
        tuple(process.inputs),
        process.output,
        context,
        state_slices=state_slices,
        action_slices=action_slices,
    )


def _idle_actions(
    stages: Mapping[str, StageInfo],
    processes: list[ProcessInfo],
    stage_origin: Mapping[str, str],
    lines: LineMap,
) -> list[str]:
    """A problem for each stage with an action that feeds no process."""
    fed = {name for p in processes for name in p.inputs}
    return [
        lines.message(
            ("stages", stage_origin[name], "action"),
            f"stage {name!r} has an action but feeds no process, so the action "
            "could never matter; add a process from it or remove the action",
        )
        for name, info in stages.items()
        if info.action_dim and name not in fed
    ]


def _build_plugins(
    stages: Mapping[str, StageInfo],
    processes: list[ProcessInfo],
    branchings: Mapping[str, BranchInfo],
    process_specs: list[Process],
    process_origin: list[int],
    stage_origin: Mapping[str, str],
    lines: LineMap,
    problems: list[str],
) -> None:
    """Every process's model, bifurcation model and reward; problems for those that fail.

    The copies of an unrolled loop share their original's plugins (one model learns from
    every visit); the originals come first in both lists.
    """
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
            block = stages[name].spec.bifurcation.model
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
