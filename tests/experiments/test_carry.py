"""Complete trials collected into a folder that can be committed, seeded back, and the
rule that conditions are compared at one revision."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tddp.core.errors import TddpError
from tddp.experiments import load_experiment, run_experiment
from tddp.experiments.carry import collect
from tddp.experiments.comparison import comparison_rows
from tddp.experiments.items import plan_items
from tddp.experiments.run import git_revision

DATA = Path(__file__).parent / "data"
INLINE = {"plugin": "local", "workers": 0}


@pytest.fixture
def experiment(tmp_path):
    text = (DATA / "offline.yaml").read_text()
    text = text.replace("../../data/", str(DATA.parent.parent / "data") + "/")
    text = text.replace("test_episodes: 2", "test_episodes: 1")
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    return load_experiment(path)


def results(folder: Path) -> dict[Path, dict]:
    return {
        p.relative_to(folder): json.loads(p.read_text())
        for p in sorted(folder.glob("trials/*/*/result.json"))
    }


def test_collect_then_seed_a_fresh_results_folder(experiment, tmp_path):
    runs, kept = tmp_path / "runs", tmp_path / "kept"
    report = run_experiment(experiment, runs, INLINE, progress=False, collect=kept)
    assert len(report.ran) == 9
    collected = results(kept)
    assert collected == results(runs) and len(collected) == 9
    assert (kept / "experiment.yaml").read_text() == experiment.text
    assert not list(kept.rglob("*.sqlite"))  # the result.json files only
    # On another machine: nothing to run, the same comparison.
    fresh = tmp_path / "fresh"
    again = run_experiment(experiment, fresh, INLINE, progress=False, collect=kept)
    assert not again.ran and len(again.skipped) == 9
    assert results(fresh) == collected
    assert (fresh / "comparison.csv").read_text() == (runs / "comparison.csv").read_text()
    # Two trials missing from the collection: only they run, and are collected.
    for path in list(kept.glob("trials/Random-4/*/result.json"))[:2]:
        path.unlink()
    other = tmp_path / "other"
    partial = run_experiment(experiment, other, INLINE, progress=False, collect=kept)
    assert len(partial.ran) == 2 and len(partial.skipped) == 7
    assert len(results(kept)) == 9


def test_only_complete_trials_are_collected(experiment, tmp_path):
    runs = tmp_path / "runs"
    run_experiment(experiment, runs, INLINE, progress=False)
    half = next(runs.glob("trials/NoLWRex/*/result.json"))
    half.write_text(half.read_text()[:100])  # as a torn copy would be
    _, items = plan_items(experiment, runs.resolve(), [], None)
    assert collect(runs, tmp_path / "kept", items, experiment.text) == 8
    assert not (tmp_path / "kept" / half.relative_to(runs)).exists()
    # A second collection adds nothing and overwrites nothing.
    assert collect(runs, tmp_path / "kept", items, experiment.text) == 0


def test_a_collected_trial_of_another_definition_is_refused(experiment, tmp_path):
    kept = tmp_path / "kept"
    run_experiment(experiment, tmp_path / "runs", INLINE, progress=False, collect=kept)
    path = next(kept.glob("trials/*/0/result.json"))
    data = json.loads(path.read_text())
    path.write_text(json.dumps({**data, "key": "0123456789abcdef"}))
    with pytest.raises(TddpError, match="another definition of condition"):
        run_experiment(experiment, tmp_path / "fresh", INLINE, progress=False, collect=kept)


def set_revision(folder: Path, revision: str, condition: str | None = None) -> None:
    for path in folder.glob(f"trials/{condition or '*'}/*/result.json"):
        data = json.loads(path.read_text())
        path.write_text(json.dumps({**data, "git": revision}))


def test_trials_of_another_revision_are_not_mixed_in(experiment, tmp_path):
    runs = tmp_path / "runs"
    run_experiment(experiment, runs, INLINE, progress=False)
    here = git_revision() or "unknown"
    rows = list(csv.DictReader((runs / "summary.csv").open()))
    assert {r["revision"] for r in rows} == {here} or git_revision() is None
    # Trials of an older revision, and two trials left to run at this one: refused.
    set_revision(runs, "0ld")
    for path in list(runs.glob("trials/Random-4/*/result.json"))[:2]:
        path.unlink()
    with pytest.raises(TddpError, match=r"0ld: Random/64 3, Random/4 1, NoLWRex 3.*this checkout"):
        run_experiment(experiment, runs, INLINE, progress=False)
    report = run_experiment(experiment, runs, INLINE, progress=False, allow_mixed_revisions=True)
    assert len(report.ran) == 2 and len(report.revisions) == 2
    compared = {r["condition"]: r for r in csv.DictReader((runs / "comparison.csv").open())}
    assert compared["Random/4"]["revisions"].split() == ["0ld", report.revisions[1]]
    assert compared["NoLWRex"]["revisions"] == "0ld"
    # Comparing the mix needs the flag too, and the message names it.
    mixed = report.results
    with pytest.raises(TddpError, match="2 revisions .*0ld: .*allow-mixed-revisions"):
        comparison_rows(mixed)
    assert len(comparison_rows(mixed, allow_mixed=True)) == 3 * 2
    # A folder of one (other) revision with nothing to run still compares.
    set_revision(runs, "0ld")
    again = run_experiment(experiment, runs, INLINE, progress=False)
    assert not again.ran and again.revisions == ["0ld"]
