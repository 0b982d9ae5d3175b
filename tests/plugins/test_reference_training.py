"""Reference states trained off-line on a database's episodes (gd's `train_references`)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from tddp.core.database import Database
from tddp.core.errors import TddpError
from tddp.core.learning import learn, warm_start
from tddp.core.task import load_task
from tddp.experiments import load_experiment, run_experiment

DATA = Path(__file__).parents[1] / "data"
# The chain of learn-task.yaml: middle = 0.6 p + 0.8 u, end = 1.5 middle − 0.2, reward
# −(end − 0.5)²: the best end state is 0.5, reached from middle = 0.7 / 1.5.
BEST_END, BEST_MIDDLE = 0.5, 0.7 / 1.5


def chain_spec(**planner) -> dict:
    spec = yaml.safe_load((DATA / "learn-task.yaml").read_text())
    spec["planner"] = {"plugin": "gd", **planner}
    return spec


@pytest.fixture(scope="module")
def random_database(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("chain") / "random.sqlite"
    task = load_task(chain_spec())
    learn(task, 20, path, 5, planner=task.planner({"plugin": "random", "samples": 1}))
    return path


def trained(database: Path, seed: int, rounds: int = 10, tolerance: float = 1e-3, **planner):
    task = load_task(copy.deepcopy(chain_spec(**planner)))
    with Database(database, readonly=True) as models:
        warm_start(task, models)
        chosen = task.planner()
        report = chosen.train_references(
            task, models, np.random.default_rng(seed), rounds, tolerance
        )
    return chosen, report


def test_training_converges_to_the_chains_best_states(random_database):
    # Small steps, one StepGDRef sweep per update: the replay has to do the work.
    planner, report = trained(random_database, 0, reference_step=0.01, reference_rounds=1)
    assert report.converged and 2 <= report.rounds <= 10
    assert report.stages == ["end", "middle"]  # `start` is pinned at every update
    assert report.updates == 20 * report.rounds and report.episodes == 20
    assert report.movement[-1] < 1e-3 and len(report.movement) == report.rounds
    assert abs(planner.search.best("end")[0] - BEST_END) < 0.01
    assert abs(planner.search.best("middle")[0] - BEST_MIDDLE) < 0.02  # through learned LWR


def test_fresh_references_are_not_there_yet(random_database):
    # What the off-line planner had before: one plan's 3 sweeps from random points.
    task = load_task(chain_spec(reference_step=0.01, reference_rounds=1))
    with Database(random_database, readonly=True) as models:
        warm_start(task, models)
        planner = task.planner()
        task.plan(
            "start", {"p": 0.3}, database=models, rng=np.random.default_rng(0), planner=planner
        )
    assert abs(planner.search.best("end")[0] - BEST_END) > 0.01


def test_training_is_deterministic_for_a_seed(random_database):
    first, report = trained(random_database, 7)
    second, again = trained(random_database, 7)
    other, _ = trained(random_database, 8)
    assert report.as_dict() == again.as_dict()
    state, same = first.state(), second.state()
    assert state.keys() == same.keys()
    assert all(np.array_equal(state[k], same[k]) for k in state)
    assert any(not np.array_equal(state[k], other.state()[k]) for k in state)


def test_bad_settings_and_no_references(random_database):
    with pytest.raises(TddpError, match="rounds >= 1"):
        trained(random_database, 0, rounds=0)
    with pytest.raises(TddpError, match="tolerance >= 0"):
        trained(random_database, 0, tolerance=-1.0)
    planner, report = trained(random_database, 0, references=False)
    assert report is None and planner.search is None


def experiment_file(tmp_path: Path, train: bool) -> Path:
    text = f"""
name: train-{train}
task: {DATA / "learn-task.yaml"}
kind: offline
trials: 1
seed: 4
offline:
  model_sets: {{Model-1: 10}}
  test_episodes: 1
  train_references: {str(train).lower()}
  reference_passes: 4
conditions:
  Grad: {{planner: {{plugin: gd, max_iterations: 5}}}}
  Random:
"""
    path = tmp_path / f"train-{train}.yaml"
    path.write_text(text)
    return path


def test_the_experiment_option_switches_the_training(tmp_path):
    results = {}
    for train in (True, False):
        out = tmp_path / str(train)
        report = run_experiment(
            load_experiment(experiment_file(tmp_path, train)),
            out,
            {"plugin": "local", "workers": 0},
            progress=False,
        )
        assert not report.failed
        results[train] = {
            r["condition"]: r
            for r in (json.loads(p.read_text()) for p in out.glob("trials/*/*/result.json"))
        }
    trained_set = results[True]["Grad"]["model_sets"]["Model-1"]
    assert 1 <= trained_set["reference_training"]["rounds"] <= 4
    assert trained_set["reference_training"]["updates"] > 0
    assert "reference_training" not in results[False]["Grad"]["model_sets"]["Model-1"]
    # Planners without references (random) are not trained, whatever the option says.
    assert "reference_training" not in results[True]["Random"]["model_sets"]["Model-1"]
    assert results[True]["Grad"]["key"] != results[False]["Grad"]["key"]


def test_the_old_name_of_reference_passes_is_read_with_a_warning(tmp_path):
    text = experiment_file(tmp_path, True).read_text()
    old = tmp_path / "old.yaml"
    old.write_text(text.replace("reference_passes: 4", "reference_rounds: 4"))
    with pytest.warns(FutureWarning, match="offline.reference_rounds is deprecated: it is now"):
        experiment = load_experiment(old)
    assert experiment.spec.offline.reference_passes == 4
    both = tmp_path / "both.yaml"
    both.write_text(
        text.replace("reference_passes: 4", "reference_passes: 4\n  reference_rounds: 3")
    )
    with pytest.raises(TddpError, match="reference_rounds is the old name of reference_passes"):
        load_experiment(both)


def sharing_experiment(tmp_path: Path) -> Path:
    text = f"""
name: share
task: {DATA / "learn-task.yaml"}
kind: offline
trials: 1
seed: 4
offline:
  model_sets: {{Model-1: 10}}
  test_episodes: 2
  reference_passes: 4
defaults:
  planner: {{plugin: gd, max_iterations: 5}}
conditions:
  Full:
  Single: {{planner: {{criteria: [evaluation]}}}}
  Step: {{planner: {{reference_step: 0.02}}}}
"""
    path = tmp_path / "share.yaml"
    path.write_text(text)
    return path


def offline_results(tmp_path: Path, folder: str, git: str | None) -> tuple[dict, Path]:
    from tddp.experiments.items import plan_items
    from tddp.experiments.trials import run_work

    out = tmp_path / folder
    models, trials = plan_items(load_experiment(sharing_experiment(tmp_path)), out, [], git)
    for item in [*models, *trials]:
        run_work(item)
    results = {t.condition: json.loads((Path(t.directory) / "result.json").read_text())
               for t in trials}  # fmt: skip
    return results, out / "models"


def test_conditions_with_the_same_training_share_it_and_plan_as_without(tmp_path, monkeypatch):
    from tddp.plugins.planners.gd.planner import GradientPlanner

    replays = []
    train = GradientPlanner.train_references

    def counted(self, *args, **kwargs):
        replays.append(self.config.reference_step)
        return train(self, *args, **kwargs)

    monkeypatch.setattr(GradientPlanner, "train_references", counted)
    alone, folder = offline_results(tmp_path, "alone", None)  # unknown revision: no sharing
    assert not list(folder.glob("*.references-*.json")) and len(replays) == 3
    replays.clear()
    shared, folder = offline_results(tmp_path, "shared", "0123abc")
    assert sorted(replays) == [0.02, 0.05]  # Single restored what Full trained
    # Full and Single train alike (criteria are not part of the training); Step does not.
    assert len(list(folder.glob("*.references-*.json"))) == 2
    for condition, result in alone.items():
        again = shared[condition]["model_sets"]["Model-1"]
        first = result["model_sets"]["Model-1"]
        assert again["reference_training"] == first["reference_training"]
        assert [e["reward"] for e in again["episodes"]] == [e["reward"] for e in first["episodes"]]
    full = shared["Full"]["model_sets"]["Model-1"]["reference_training"]
    assert full != shared["Step"]["model_sets"]["Model-1"]["reference_training"]


def test_a_damaged_shared_training_is_trained_again(tmp_path):
    import shutil

    def outcome(results):
        return {c: (r["model_sets"]["Model-1"]["reference_training"],
                    [e["reward"] for e in r["model_sets"]["Model-1"]["episodes"]])
                for c, r in results.items()}  # fmt: skip

    shared, folder = offline_results(tmp_path, "shared", "0123abc")
    files = sorted(folder.glob("*.references-*.json"))
    for path in files:
        path.write_text('{"report": {"rounds": 1}, "state": {"points|end|states": [')
    shutil.rmtree(tmp_path / "shared" / "trials")
    again, _ = offline_results(tmp_path, "shared", "0123abc")
    assert outcome(again) == outcome(shared)
    assert all(json.loads(path.read_text())["report"]["rounds"] >= 1 for path in files)
