"""What every result.json records about its software and machine (issues 25.6 and 27.1)."""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

import yaml

from tddp.experiments import load_experiment, run_experiment
from tddp.experiments.trials import plugin_distributions, versions

ROOT = Path(__file__).parents[2]
DATA = Path(__file__).parent / "data"


def test_versions_name_the_distributions_of_the_task_plugins_and_their_requirements():
    pouring = yaml.safe_load((ROOT / "tasks" / "pouring" / "st5.yaml").read_text())
    names = plugin_distributions(pouring)
    assert names[:2] == ["tddp", "tddp-pouring"]  # the plugins' own, then what they need
    assert {"mujoco", "dm-control"} <= set(names)
    recorded = versions(pouring)
    assert recorded["tddp-pouring"] == importlib.metadata.version("tddp-pouring")
    assert recorded["mujoco"] == importlib.metadata.version("mujoco")


def test_a_task_of_standard_plugins_records_no_simulator():
    toy = yaml.safe_load((ROOT / "examples" / "tasks" / "toy-chain.yaml").read_text())
    assert plugin_distributions(toy) == ["tddp"]
    recorded = versions(toy)
    assert "tddp-pouring" not in recorded and "mujoco" not in recorded
    assert {"python", "tddp", "numpy", "numba"} <= set(recorded)


def test_a_result_records_the_platform_and_the_versions(tmp_path):
    experiment = load_experiment(DATA / "online.yaml")
    out = tmp_path / "out"
    report = run_experiment(experiment, out, {"plugin": "local", "workers": 0}, progress=False)
    assert report.ran and not report.failed
    result = json.loads(next((out / "trials").glob("*/*/result.json")).read_text())
    platform = result["platform"]
    assert platform["reproducible_mode"] in ("on", "off", "partly")
    assert platform["machine"] and platform["python"]
    assert {"library", "coretype"} <= set(platform["blas"])
    assert platform["numba_target"]["cpu"]
    assert platform["versions"]["numpy"] == importlib.metadata.version("numpy")
    assert "mujoco" not in result["versions"]  # the online test task has no simulator
