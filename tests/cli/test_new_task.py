"""``tddp new-task NAME`` writes a task file and a plugin module that validate as written."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import yaml

from tddp.core import registry
from tddp.scaffold import new_task
from tddp.testing import check_model


def tddp(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "tddp.cli", *args], cwd=cwd, capture_output=True, text=True
    )


def test_new_task_writes_files_that_validate(tmp_path):
    made = tddp("new-task", "pendulum", cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    assert (tmp_path / "pendulum.yaml").exists() and (tmp_path / "pendulum_plugins.py").exists()
    checked = tddp("validate", "pendulum.yaml", "--plugins", "pendulum_plugins.py", cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr
    assert "valid task 'pendulum' — 3 stages, 2 processes" in checked.stdout
    text = (tmp_path / "pendulum.yaml").read_text()
    assert text.count("#") > 10  # commented, for a person to fill in
    assert yaml.safe_load(text)["name"] == "pendulum"


def test_new_task_refuses_to_overwrite(tmp_path):
    (tmp_path / "mine_plugins.py").write_text("# my own work\n")
    refused = tddp("new-task", "mine", cwd=tmp_path)
    assert refused.returncode == 1
    assert "already exist" in refused.stderr
    assert (tmp_path / "mine_plugins.py").read_text() == "# my own work\n"
    assert not (tmp_path / "mine.yaml").exists()


def test_new_task_rejects_names_that_are_not_file_stems(tmp_path):
    refused = tddp("new-task", "../escape", cwd=tmp_path)
    assert refused.returncode == 1
    assert "letters, digits" in refused.stderr


def test_skeleton_model_passes_check_model_and_plans(tmp_path):
    new_task("skel", tmp_path)
    registry.load_module(str(tmp_path / "skel_plugins.py"))
    import tddp as api

    task = api.load_task(tmp_path / "skel.yaml")
    model = task.graph.processes[0].model
    report = check_model(model, np.random.default_rng(0).uniform(-1, 1, (6, 2)))
    assert report.jacobian_compared
    plan = task.plan("start", {"x": 0.2}, seed=0)
    assert set(plan.actions) == {"start"}
    assert -0.5 <= plan.actions["start"]["push"] <= 0.5
