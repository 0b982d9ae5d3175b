"""Scoring many candidates under a memory budget: chunks of rows, the same J as one batch.

One evaluation of B candidates holds, per process, the input belief's covariance
(B, D_in, D_in), the output's (B, D_out, D_out) and the Jacobian (B, D_out, D_in), with
temporaries of the same size: 100 000 samples of 100 actions are 7.6 GiB in one array.
The planners score their large candidate sets (random samples, gd's and ilqr's initial
samples and gd's probe, cma's populations) through `scores`, which evaluates at most
`chunk_rows` candidates at a time so that one evaluation stays within the budget.
Candidates are independent rows, so the scores are those of one batch, bit for bit: a
chunk holds a power of two or a multiple of `ALIGN` candidates, so that the BLAS kernels,
which work on blocks of a few rows, meet every candidate at the same place in a block as
in one batch (with a chunk of, say, 7 rows the last bits differ). A set that fits is
evaluated as one batch, as before.

The budget is ``TDDP_MEMORY_BUDGET`` in bytes, or with a unit (``512MiB``, ``2GiB``,
``100MB``), 256 MiB by default (docs/planning.md, "Memory"). A task whose single
candidate would not fit is refused when its planner is made (`check_budget`), before a
run starts, with the sizes named.
"""

from __future__ import annotations

import os
import re

import numpy as np

from tddp.core.errors import TddpError

#: The environment variable of the budget.
BUDGET_VARIABLE = "TDDP_MEMORY_BUDGET"
#: The default budget of one evaluation: 256 MiB.
DEFAULT_BUDGET = 256 * 2**20
#: Arrays of one candidate's evaluation, as a multiple of the beliefs and Jacobians it
#: keeps: the temporaries of assembling inputs, J Σ Jᵀ and the rewards' expansions
#: (measured: 100 000 samples of 100 actions peak at about 3 × their covariances).
TEMPORARIES = 4
#: Chunks of at least this many candidates are a multiple of it (else a power of two).
ALIGN = 256
_UNITS = {
    "": 1, "b": 1,
    "kb": 10**3, "mb": 10**6, "gb": 10**9,
    "kib": 2**10, "mib": 2**20, "gib": 2**30,
}  # fmt: skip
_BUDGET = re.compile(r"^\s*([0-9]+(?:\.[0-9]+)?)\s*([a-z]*)\s*$")


def memory_budget() -> int:
    """The budget in bytes: ``TDDP_MEMORY_BUDGET``, else `DEFAULT_BUDGET`."""
    text = os.environ.get(BUDGET_VARIABLE)
    if text is None or not text.strip():
        return DEFAULT_BUDGET
    match = _BUDGET.match(text.lower())
    if match is None or match.group(2) not in _UNITS:
        raise TddpError(
            f"{BUDGET_VARIABLE}={text[:40]!r}: expected bytes or a size such as 256MiB, "
            "2GiB or 500MB"
        )
    value = float(match.group(1)) * _UNITS[match.group(2)]
    if not 2**20 <= value <= 2**50:
        raise TddpError(f"{BUDGET_VARIABLE}={text[:40]!r}: expected 1 MiB to 1 PiB")
    return int(value)


def _mib(size: float) -> str:
    return f"{size / 2**20:.1f} MiB"


def candidate_bytes(graph, stages=None) -> tuple[int, str]:
    """Bytes of one candidate's evaluation over the processes into ``stages`` (default
    every stage), and the largest process by name (for messages)."""
    wanted = None if stages is None else set(stages)
    total, largest, name = 0, -1, ""
    for process in graph.process_order:
        if wanted is not None and process.output not in wanted:
            continue
        ctx = process.context
        d_in, d_out = ctx.input_dim, ctx.output_dim
        size = d_in * d_in + d_in + d_out * d_out + d_out * d_in + d_out
        total += size
        if size > largest:
            largest, name = size, f"{ctx.name} ({d_in} inputs, {d_out} outputs)"
    for stage, info in graph.stages.items():
        if wanted is None or stage in wanted:
            dim = info.context.dim
            total += dim * dim + dim + info.action_dim
    return 8 * TEMPORARIES * max(total, 1), name


def check_budget(task, planner: str) -> None:
    """Refuse a task of which even one candidate's evaluation exceeds the budget."""
    if task is None or getattr(task, "graph", None) is None:
        return
    budget = memory_budget()
    need, largest = candidate_bytes(task.graph)
    if need > budget:
        raise TddpError(
            f"planner {planner!r}: one candidate's evaluation needs about {_mib(need)} "
            f"(largest process {largest}), more than the memory budget of {_mib(budget)}; "
            f"set {BUDGET_VARIABLE} higher (e.g. {BUDGET_VARIABLE}={-(-need // 2**20)}MiB) "
            "or give the processes fewer inputs"
        )


def chunk_rows(problem, budget: int | None = None) -> int:
    """How many candidates of ``problem`` one evaluation may hold under the budget."""
    budget = memory_budget() if budget is None else budget
    need, largest = candidate_bytes(problem.graph, problem.stages)
    if need > budget:
        raise TddpError(
            f"planning from {problem.stage!r}: one candidate's evaluation needs about "
            f"{_mib(need)} (largest process {largest}), more than the memory budget of "
            f"{_mib(budget)} ({BUDGET_VARIABLE})"
        )
    return _aligned(budget // need)


def _aligned(rows: int) -> int:
    """``rows`` rounded down to a multiple of `ALIGN`, or below it to a power of two."""
    if rows >= ALIGN:
        return rows - rows % ALIGN
    return 1 << (max(rows, 1).bit_length() - 1)


def scores(problem, candidates: np.ndarray, criterion=None, means: bool = False, budget=None):
    """J (B,) of ``candidates`` (B, K) without gradients, in chunks under the budget.

    With ``means``, also the predicted means ``{stage: (B, D)}`` of ``problem.stages``.
    Returns ``(values, means or None)``.
    """
    rows = chunk_rows(problem, budget)
    if len(candidates) <= rows:
        result = problem.evaluate(candidates, criterion, gradient=False)
        predicted = {s: result.rollout.means[s] for s in problem.stages} if means else None
        return result.value, predicted
    values, parts = [], []
    for start in range(0, len(candidates), rows):
        result = problem.evaluate(candidates[start : start + rows], criterion, gradient=False)
        values.append(np.asarray(result.value))
        if means:
            parts.append({s: result.rollout.means[s] for s in problem.stages})
        del result  # free this chunk's beliefs before the next one
    predicted = None
    if means:
        predicted = {s: np.concatenate([p[s] for p in parts]) for s in problem.stages}
    return np.concatenate(values), predicted
