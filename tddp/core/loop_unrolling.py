"""Loops unrolled into a tree: a process back to an earlier stage, with a bound on visits.

A process with ``visits: n`` leads from stages after its ``to`` stage T back to T. The
planning graph holds the stages from T on (T and every stage after it, without the
loop) n times: the k-th copy of a stage is named ``stage#k`` (k = 2 … n), the loop
process produces T#k from the (k − 1)-th copy of its inputs, and the last copy has no
loop process. Each copy shares its original's models and rewards, so J counts the
rewards of every visit, weighted by the probabilities of the branches that lead there.
"""

from __future__ import annotations

from tddp.core.lazy import networkx as nx
from tddp.core.loader import LineMap
from tddp.core.schema import Process, Stage, TaskSpec

SEPARATOR = "#"


def copy_name(name: str, visit: int) -> str:
    """The name of the ``visit``-th copy of a stage (the first is the stage itself)."""
    return name if visit == 1 else f"{name}{SEPARATOR}{visit}"


def unroll(
    spec: TaskSpec, lines: LineMap, problems: list[str]
) -> tuple[dict[str, Stage], list[Process], list[int], dict[str, str]]:
    """The stages and processes of the planning tree, and where each came from.

    Returns:
        ``(stages, processes, process_origin, stage_origin)``: ``processes`` holds the
        task's processes at their own indices (a loop process as its first copy), then
        the copies; ``process_origin[i]`` is the index in ``spec.processes`` of the
        process ``processes[i]`` copies, ``stage_origin`` each stage's original name.
    """
    stages = dict(spec.stages)
    processes = list(spec.processes)
    process_origin = list(range(len(processes)))
    stage_origin = {name: name for name in stages}
    loops = [i for i, p in enumerate(processes) if p.visits is not None]
    if not loops:
        return stages, processes, process_origin, stage_origin
    forward = nx.DiGraph()
    forward.add_nodes_from(stages)
    for i, p in enumerate(processes):
        if i not in loops:
            forward.add_edges_from((name, p.output) for name in p.inputs if name in stages)
    regions = {}
    for i in loops:
        loop = processes[i]
        loc = ("processes", i)
        names = [*loop.inputs, loop.output]
        if any(name not in stages for name in names):
            continue  # reported as a missing stage by the graph
        below = {loop.output, *nx.descendants(forward, loop.output)}
        region = [name for name in stages if name in below]  # the stages' own order
        outside = [name for name in loop.inputs if name not in region]
        if outside:
            problems.append(
                lines.message(
                    loc + ("visits",),
                    f"a loop leads back to an earlier stage, but {loop.output!r} comes "
                    f"before none of its inputs {outside}; remove 'visits' from a process "
                    "that goes forward",
                )
            )
            continue
        clash = [s for s in stages for k in range(2, loop.visits + 1) if copy_name(s, k) in stages]
        if clash:
            problems.append(
                lines.message(
                    loc + ("visits",),
                    f"stage names ending in '{SEPARATOR}<visit>' are kept for the copies of an "
                    f"unrolled loop; rename {sorted(set(clash))}",
                )
            )
            continue
        regions[i] = region
    for i, region in regions.items():
        others = [j for j in regions if j != i and set(regions[j]) & set(region)]
        if others:
            problems.append(
                lines.message(
                    ("processes", i, "visits"),
                    f"the loops of processes[{i}] and processes[{others[0]}] share stages; "
                    "only loops over disjoint stages are unrolled",
                )
            )
    if problems:
        return stages, processes, process_origin, stage_origin
    for i, region in regions.items():
        loop = processes[i]
        body = [(j, p) for j, p in enumerate(spec.processes) if j not in loops]
        body = [(j, p) for j, p in body if p.output in region and p.output != loop.output]
        for k in range(2, loop.visits + 1):
            rename = {name: copy_name(name, k) for name in region}
            for name in region:
                stages[rename[name]] = _copy_stage(stages[name], rename)
                stage_origin[rename[name]] = name
            back = _copy_process(loop, {n: copy_name(n, k - 1) for n in region}, visits=None)
            back = back.model_copy(update={"output": rename[loop.output]})
            if k == 2:
                processes[i] = back
            else:
                processes.append(back)
                process_origin.append(i)
            for j, p in body:
                processes.append(_copy_process(p, rename))
                process_origin.append(j)
    return stages, processes, process_origin, stage_origin


def _copy_stage(stage: Stage, rename: dict[str, str]) -> Stage:
    update = {}
    if isinstance(stage.select, list):  # a count stays a count of the copy's successors
        update["select"] = [rename.get(s, s) for s in stage.select]
    if stage.bifurcation is not None:
        branches = [rename.get(s, s) for s in stage.bifurcation.branches]
        update["bifurcation"] = stage.bifurcation.model_copy(update={"branches": branches})
    return stage.model_copy(update=update)


def _copy_process(process: Process, rename: dict[str, str], visits: int | None = None) -> Process:
    return process.model_copy(
        update={
            "inputs": [rename.get(s, s) for s in process.inputs],
            "output": rename.get(process.output, process.output),
            "visits": visits,
        }
    )
