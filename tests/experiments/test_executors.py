"""The same experiment on local, dask and ray (2 workers each, real local clusters)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tddp.core import registry
from tddp.experiments import load_experiment, run_experiment
from tddp.plugins.executors.base import call

DATA = Path(__file__).parent / "data"


def per_trial(directory: Path) -> dict:
    out = {}
    for path in sorted(directory.glob("trials/*/*/result.json")):
        result = json.loads(path.read_text())
        out[(result["condition"], result["trial"])] = (
            result["seed"],
            [(e["index"], e["status"], e["reward"]) for e in result["episodes"]],
        )
    return out


@pytest.fixture(scope="module")
def experiment():
    return load_experiment(DATA / "online.yaml")


@pytest.fixture(scope="module")
def reference(experiment, tmp_path_factory):
    directory = tmp_path_factory.mktemp("inline")
    report = run_experiment(
        experiment, directory, {"plugin": "local", "workers": 0}, progress=False
    )
    assert not report.failed
    return per_trial(directory)


@pytest.mark.parametrize("plugin", ["local", "dask", "ray"])
def test_identical_results_on_every_executor(plugin, experiment, reference, tmp_path):
    pytest.importorskip({"local": "json", "dask": "distributed", "ray": "ray"}[plugin])
    report = run_experiment(experiment, tmp_path, {"plugin": plugin, "workers": 2}, progress=False)
    assert not report.failed, report.failed
    assert len(report.ran) == 6
    results = per_trial(tmp_path)
    assert results == reference
    # Common random numbers: trial k has the same seed and start states in every condition.
    seeds = {trial: {results[(c, trial)][0] for c in ("Random/64", "Random/8", "Linear")}
             for trial in (0, 1)}  # fmt: skip
    assert all(len(s) == 1 for s in seeds.values()) and seeds[0] != seeds[1]


def square(x):
    if x == 3:
        raise ValueError("three")
    return x * x


@pytest.mark.parametrize("workers", [0, 2])
def test_local_map_yields_every_item_and_reports_errors(workers):
    with registry.make("executor", {"plugin": "local", "workers": workers}) as pool:
        outcomes = {o.index: o for o in pool.map(square, [1, 2, 3, 4])}
    assert sorted(outcomes) == [0, 1, 2, 3]
    assert [outcomes[i].value for i in (0, 1, 3)] == [1, 4, 16]
    assert outcomes[2].value is None and "ValueError: three" in outcomes[2].error


def test_call_catches_the_exception():
    outcome = call(square, 5, 3)
    assert outcome.index == 5 and "three" in outcome.error
