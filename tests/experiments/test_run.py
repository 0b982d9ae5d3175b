"""Results folder details: per-trial model sets, refusing mixed definitions, missing extras."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

from tddp.core import registry
from tddp.core.errors import TddpError
from tddp.experiments import load_experiment, run_experiment
from tddp.experiments.items import model_seed, trial_seed

DATA = Path(__file__).parent / "data"
INLINE = {"plugin": "local", "workers": 0}


def offline_file(tmp_path, **changes) -> Path:
    text = (
        (DATA / "offline.yaml")
        .read_text()
        .replace("../../data/", str(DATA.parent.parent / "data") + "/")
    )
    for old, new in changes.items():
        text = text.replace(old, new)
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    return path


def test_offline_results_layout_and_summary(tmp_path):
    experiment = load_experiment(offline_file(tmp_path))
    out = tmp_path / "out"
    report = run_experiment(experiment, out, INLINE, progress=False)
    assert len(report.ran) == 9 and not report.failed
    # One random-action database per model set, shared by the three conditions; done marker.
    sets = sorted(p.name.rsplit("-", 1)[0] for p in (out / "models").glob("*.json"))
    assert sets == ["Model-1", "Model-2"]
    assert len(list((out / "models").glob("*.sqlite"))) == 2
    result = json.loads((out / "trials" / "Random-4" / "2" / "result.json").read_text())
    assert result["seed"] == trial_seed(3, 2)
    assert set(result["model_sets"]) == {"Model-1", "Model-2"}
    assert [len(s["episodes"]) for s in result["model_sets"].values()] == [2, 2]
    assert result["model_sets"]["Model-1"]["samples"] == 12 * 2  # two learned processes
    assert result["configuration"]["task"]["planner"] == {"plugin": "random", "samples": 4}
    assert "numpy" in result["versions"]
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert len(rows) == 3 * 3 * 2
    assert {r["model_set"] for r in rows} == {"Model-1", "Model-2"}
    # comparison.csv: a row per condition and model set, paired with the first condition.
    compared = list(csv.DictReader((out / "comparison.csv").open()))
    assert len(compared) == 3 * 2
    first = experiment.conditions[0].name
    for row in compared:
        assert int(row["trials"]) == 3 and int(row["episodes"]) == 3 * 2
        low, rate, high = (float(row[k]) for k in ("failure_low", "failure_rate", "failure_high"))
        assert 0 <= low <= rate <= high <= 1
        if row["condition"] == first:
            assert row["baseline"] == "" and row["difference"] == ""
        else:
            assert row["baseline"] == first and int(row["paired_trials"]) == 3
            wins, losses, ties = (int(row[k]) for k in ("wins", "losses", "ties"))
            assert wins + losses + ties == 3


def test_per_trial_model_sets(tmp_path):
    path = offline_file(
        tmp_path, **{"test_episodes: 2": "test_episodes: 1\n  shared_models: false"}
    )
    out = tmp_path / "out"
    run_experiment(load_experiment(path), out, INLINE, progress=False)
    assert not list(out.glob("trials/*/*/models"))
    assert not list((out / "models").glob("*.sqlite"))  # none shared
    databases = sorted(out.glob("models/trial-*/Model-1-*.sqlite"))
    assert len(databases) == 3  # one per trial, for every condition
    assert model_seed(3, 0) != model_seed(3, 1)


def test_a_changed_definition_is_refused_not_mixed_in(tmp_path):
    out = tmp_path / "out"
    run_experiment(load_experiment(offline_file(tmp_path)), out, INLINE, progress=False)
    changed = load_experiment(offline_file(tmp_path, **{"test_episodes: 2": "test_episodes: 3"}))
    with pytest.raises(TddpError, match="another definition of condition"):
        run_experiment(changed, out, INLINE, progress=False)


@pytest.mark.parametrize("plugin, module", [("dask", "distributed"), ("ray", "ray")])
def test_a_missing_library_names_the_extra(plugin, module, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` fail
    executor = registry.make("executor", {"plugin": plugin, "workers": 1})
    with pytest.raises(ImportError, match=rf'pip install "tddp\[{plugin}\]"'):
        list(executor.map(len, [[1]]))
