"""Large candidate sets are scored in chunks under a memory budget (planners/batches.py):
the same scores and plans as one batch, bounded memory, and a task of which one
candidate cannot fit is refused before it plans."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import tddp
from tddp.plugins.planners.batches import (
    BUDGET_VARIABLE,
    DEFAULT_BUDGET,
    _aligned,
    candidate_bytes,
    chunk_rows,
    memory_budget,
    scores,
)


def wide_task(actions: int, planner: dict, model: str = "linear"):
    """One stage of ``actions`` actions and a state, then a middle and a rewarded end."""
    names = {f"u{i}": [-1.0, 1.0] for i in range(actions)}
    weights = [[0.01 * (1 + i % 7) for i in range(actions)]]
    block = {"plugin": model, "A": [[0.9]], "B": weights}
    return tddp.load_task(
        {
            "name": "wide",
            "stages": {
                "s0": {"state": {"p": [-1.0, 1.0]}, "action": names},
                "mid": {"state": {"q": [-2.0, 2.0]}, "action": {"v": [-1.0, 1.0]}},
                "end": {
                    "state": {"r": None},
                    "reward": {"plugin": "quadratic", "target": {"r": 0.3}, "weight": {"r": 1.0}},
                },
            },
            "processes": [
                {"from": ["s0"], "to": "mid", "model": block},
                {
                    "from": ["mid"],
                    "to": "end",
                    "model": {"plugin": "linear", "A": [[1.1]], "B": [[0.5]], "noise": 0.01},
                },
            ],
            "planner": planner,
        }
    )


def problem_of(task):
    return task.problem("s0", task.belief("s0", {"p": 0.2}))


def test_chunks_score_exactly_as_one_batch():
    task = wide_task(30, {"plugin": "random"})
    problem = problem_of(task)
    candidates = problem.random(np.random.default_rng(3), 1000)
    whole, whole_means = scores(problem, candidates, means=True, budget=2**40)
    one = candidate_bytes(problem.graph, problem.stages)[0]
    assert chunk_rows(problem, budget=15 * one) == 8  # a power of two: 125 chunks
    parts, part_means = scores(problem, candidates, means=True, budget=15 * one)
    assert np.array_equal(whole, parts)
    assert whole_means.keys() == part_means.keys() == {"mid", "end"}
    for stage in whole_means:
        assert np.array_equal(whole_means[stage], part_means[stage])
    reference = problem.evaluate(candidates, gradient=False)
    assert np.array_equal(reference.value, parts)


@pytest.mark.parametrize(
    "planner",
    [
        {"plugin": "random", "samples": 3000},
        {"plugin": "gd", "init_samples": 3000, "max_iterations": 3},
        {"plugin": "ilqr", "init_samples": 500, "starts": 3, "max_iterations": 3},
        {"plugin": "cma", "budget": 200, "population": 50},
    ],
)
def test_a_tiny_budget_gives_the_same_plan(planner, monkeypatch):
    def plan():
        task = wide_task(40, planner)
        return task.plan("s0", {"p": 0.2}, seed=5)

    whole = plan()
    monkeypatch.setenv(BUDGET_VARIABLE, "1MiB")  # a few dozen candidates per evaluation
    chunked = plan()
    assert np.array_equal(whole.vector, chunked.vector)
    assert whole.value == chunked.value


@pytest.mark.parametrize(
    ("rows", "aligned"), [(0, 1), (1, 1), (7, 4), (8, 8), (255, 128), (256, 256), (1000, 768)]
)
def test_chunks_are_a_power_of_two_or_a_multiple_of_256(rows, aligned):
    assert _aligned(rows) == aligned


def test_the_peak_memory_of_scoring_stays_near_the_budget():
    task = wide_task(100, {"plugin": "random"})
    problem = problem_of(task)
    candidates = problem.random(np.random.default_rng(0), 4000)  # 3.2 MB themselves
    one = candidate_bytes(problem.graph, problem.stages)[0]
    budget = 4 * 2**20

    def peak(budget):
        tracemalloc.start()
        try:
            scores(problem, candidates, budget=budget)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    chunked = peak(budget)
    whole = peak(2**40)
    assert chunked < budget + candidates.nbytes, (chunked, budget)
    assert whole > 4 * chunked  # one batch holds every candidate's beliefs
    assert one * 4000 > 10 * budget  # the case is one that needs chunks


def test_a_task_whose_one_candidate_exceeds_the_budget_is_refused_when_planned(monkeypatch):
    monkeypatch.setenv(BUDGET_VARIABLE, "1MiB")
    for planner in ("random", "gd", "ilqr", "cma"):  # (251, 251) input covariances
        task = wide_task(250, {"plugin": planner})
        with pytest.raises(tddp.TddpError) as caught:
            task.planner()
        message = str(caught.value)
        assert f"planner {planner!r}: one candidate's evaluation needs about" in message
        assert "s0->mid (251 inputs, 1 outputs)" in message
        assert "more than the memory budget of 1.0 MiB" in message
        assert "TDDP_MEMORY_BUDGET=2MiB" in message
    monkeypatch.setenv(BUDGET_VARIABLE, "2MiB")
    task.planner()  # now it fits


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (None, DEFAULT_BUDGET),
        ("", DEFAULT_BUDGET),
        ("268435456", 2**28),
        ("512MiB", 512 * 2**20),
        ("1.5 GiB", int(1.5 * 2**30)),
        ("100MB", 10**8),
        ("2gib", 2 * 2**30),
    ],
)
def test_the_budget_is_read_from_the_environment(text, expected, monkeypatch):
    if text is None:
        monkeypatch.delenv(BUDGET_VARIABLE, raising=False)
    else:
        monkeypatch.setenv(BUDGET_VARIABLE, text)
    assert memory_budget() == expected


@pytest.mark.parametrize("text", ["lots", "-5MiB", "12 parsecs", "1e999", "nan", "10", "2PiB0"])
def test_a_bad_budget_is_one_clear_error(text, monkeypatch):
    monkeypatch.setenv(BUDGET_VARIABLE, text)
    with pytest.raises(tddp.TddpError, match=BUDGET_VARIABLE):
        memory_budget()
