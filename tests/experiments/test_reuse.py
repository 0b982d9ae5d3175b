"""Trials of another experiment that are the same computation fill a run's trials."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tddp.core.errors import TddpError
from tddp.experiments import load_experiment, run_experiment
from tddp.experiments import run as run_module

DATA = Path(__file__).parent / "data"
INLINE = {"plugin": "local", "workers": 0}


def _experiment(tmp_path: Path, name: str, conditions: str) -> object:
    text = (DATA / "online.yaml").read_text()
    text = text.replace("../../data/", str(DATA.parent.parent / "data") + "/")
    text = text.replace("name: tiny-online", f"name: {name}")
    head = text[: text.index("conditions:")]
    path = tmp_path / f"{name}.yaml"
    path.write_text(head + conditions)
    return load_experiment(path)


@pytest.fixture
def revision(monkeypatch):
    monkeypatch.setattr(run_module, "git_revision", lambda: "a" * 40)
    return "a" * 40


def rewards(folder: Path, condition: str) -> list[list[float]]:
    out = []
    for trial in (0, 1):
        data = json.loads((folder / "trials" / condition / str(trial) / "result.json").read_text())
        out.append([e["reward"] for e in data["episodes"]])
    return out


def test_the_same_computation_is_copied_and_equals_a_run(tmp_path, revision):
    first = _experiment(
        tmp_path, "first", "conditions:\n  Random/64:\n  Random/8: {planner: {samples: 8}}\n"
    )
    second = _experiment(
        tmp_path, "second", "conditions:\n  Again:\n  Other: {planner: {samples: 16}}\n"
    )
    run_experiment(first, tmp_path / "first", INLINE, progress=False)
    report = run_experiment(
        second, tmp_path / "second", INLINE, progress=False, reuse=[tmp_path / "first"]
    )
    assert report.reused == [("Again", 0), ("Again", 1)]
    assert sorted(report.ran) == [("Other", 0), ("Other", 1)]
    result = json.loads((tmp_path / "second/trials/Again/1/result.json").read_text())
    assert result["experiment"] == "second" and result["condition"] == "Again"
    assert result["reused_from"]["condition"] == "Random/64"
    assert (tmp_path / "second/trials/Again/1/db.sqlite").is_file()
    # What the copy says is what running it gives.
    fresh = run_experiment(second, tmp_path / "fresh", INLINE, progress=False)
    assert len(fresh.ran) == 4 and not fresh.reused
    assert rewards(tmp_path / "second", "Again") == rewards(tmp_path / "fresh", "Again")
    assert rewards(tmp_path / "second", "Again") == rewards(tmp_path / "first", "Random-64")
    # Run again: the copies are complete trials of their own.
    again = run_experiment(second, tmp_path / "second", INLINE, progress=False)
    assert not again.ran and len(again.skipped) == 4


def test_other_revisions_and_other_definitions_are_not_reused(tmp_path, revision):
    first = _experiment(tmp_path, "first", "conditions:\n  Random/64:\n")
    run_experiment(first, tmp_path / "first", INLINE, progress=False)
    path = tmp_path / "first/trials/Random-64/0/result.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "git": "b" * 40}))
    second = _experiment(
        tmp_path, "second", "conditions:\n  Again:\n  Other: {planner: {samples: 16}}\n"
    )
    report = run_experiment(
        second, tmp_path / "second", INLINE, progress=False, reuse=[tmp_path / "first"]
    )
    assert report.reused == [("Again", 1)]  # trial 0 was run at another revision
    assert ("Again", 0) in report.ran


def test_a_folder_that_is_not_a_results_folder_is_refused(tmp_path, revision):
    second = _experiment(tmp_path, "second", "conditions:\n  Again:\n")
    (tmp_path / "empty").mkdir()
    with pytest.raises(TddpError, match="not a results folder"):
        run_experiment(
            second, tmp_path / "second", INLINE, progress=False, reuse=[tmp_path / "empty"]
        )
