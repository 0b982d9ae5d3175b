"""The executor's work items: pydantic models, picklable, keyed by definition alone."""

from __future__ import annotations

import pickle
from pathlib import Path

import pydantic
import pytest

from tddp.experiments import load_experiment
from tddp.experiments.items import ModelSetItem, TrialItem, plan_items

DATA = Path(__file__).parent / "data"


def experiment(tmp_path):
    text = (DATA / "offline.yaml").read_text()
    text = text.replace("../../data/", str(DATA.parent.parent / "data") + "/")
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    return load_experiment(path)


def test_items_are_typed_picklable_and_keyed_by_their_definition(tmp_path):
    spec = experiment(tmp_path)
    models, trials = plan_items(spec, tmp_path / "one", ["plugins.py"], "abc")
    assert trials and all(isinstance(t, TrialItem) for t in trials)
    assert models and all(isinstance(m, ModelSetItem) for m in models)
    assert all(t.offline is not None and t.offline.model_sets for t in trials)
    assert pickle.loads(pickle.dumps(trials[0])) == trials[0]
    # The key does not depend on the folder, the plugin modules or the revision...
    _, elsewhere = plan_items(spec, tmp_path / "two", [], None)
    assert [t.key for t in elsewhere] == [t.key for t in trials]
    # ...and differs between trials.
    assert len({t.key for t in trials}) == len(trials)
    with pytest.raises(pydantic.ValidationError):
        TrialItem(**{**trials[0].model_dump(), "episodes": 3})
