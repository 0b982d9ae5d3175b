"""The graph's structural checks: unknown stage names and cycles, as located messages."""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

from tddp.core.lazy import networkx as nx
from tddp.core.loader import LineMap


def missing_stage(name: str, stages: Mapping[str, Any]) -> str:
    """That stage ``name`` does not exist, with the closest names of ``stages``."""
    close = difflib.get_close_matches(name, list(stages), n=2, cutoff=0.5)
    hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
    return f"stage {name!r} does not exist{hint} (stages: {', '.join(stages)})"


def cycle_problems(digraph: nx.DiGraph, order: list[str], lines: LineMap) -> list[str]:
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
