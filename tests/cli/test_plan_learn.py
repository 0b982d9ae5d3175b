"""`tddp plan`, `tddp learn` and `tddp export` from the command line."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

import tddp
from tddp.cli import app

ROOT = Path(__file__).parents[2]
TOY = ROOT / "examples" / "tasks" / "toy-chain.yaml"
LEARN = ROOT / "tests" / "data" / "learn-task.yaml"
runner = CliRunner()


def test_plan_prints_json_with_actions_within_bounds():
    result = runner.invoke(app, ["plan", str(TOY), "--stage", "start", "--state", '{"p": 0.2}'])
    assert result.exit_code == 0, result.output
    plan = json.loads(result.output)
    assert set(plan["actions"]) == {"start"}
    assert -0.5 <= plan["actions"]["start"]["u"] <= 0.5
    assert plan["value"] <= 0.0 and plan["produced_by"] == "random"
    assert plan["fallback"] is None  # the task's own planner is random


def test_plan_errors_are_one_line_and_located():
    bad_json = runner.invoke(app, ["plan", str(TOY), "--stage", "start", "--state", "{p: 1}"])
    assert bad_json.exit_code == 1 and "--state is not valid JSON" in bad_json.output
    bad_stage = runner.invoke(app, ["plan", str(TOY), "--stage", "stat", "--state", "{}"])
    assert bad_stage.exit_code == 1 and "did you mean 'start'" in bad_stage.output


def test_learn_then_plan_with_models_from_the_database(tmp_path):
    db = tmp_path / "run.sqlite"
    result = runner.invoke(app, ["learn", str(LEARN), "-n", "12", "--db", str(db), "--seed", "2"])
    assert result.exit_code == 0, result.output
    assert "12 episodes run" in result.output and "learning curve" in result.output
    # Without the database the LWR models know nothing: the plan is random.
    cold = json.loads(
        runner.invoke(app, ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}']).output
    )
    assert (
        cold["produced_by"] == "random"
        and cold["fallback"]["from"] == "random"
        and "cannot predict yet" in cold["fallback"]["reason"]
        and cold["value"] is None
    )
    warm = runner.invoke(
        app, ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}', "--db", str(db)]
    )
    assert warm.exit_code == 0, warm.output
    plan = json.loads(warm.output)
    assert (
        plan["produced_by"] == "random"  # the task's planner: the best of 64 samples
        and plan["fallback"] is None
        and plan["value"] > -0.2
    )
    again = runner.invoke(app, ["learn", str(LEARN), "-n", "12", "--db", str(db), "--seed", "2"])
    assert "0 episodes run, 12 already done" in again.output


def test_export_writes_csv_and_json(tmp_path):
    db = tmp_path / "run.sqlite"
    tddp.learn(tddp.load_task(TOY), 3, db, seed=0, progress=False)
    result = runner.invoke(
        app,
        ["export", str(db), "--csv", str(tmp_path / "csv"), "--json", str(tmp_path / "all.json")],
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "csv" / "episodes.csv").read_text().count("\n") == 4
    assert len(json.loads((tmp_path / "all.json").read_text())["episodes"]) == 3
    missing = runner.invoke(app, ["export", str(tmp_path / "none.sqlite"), "--json", "x.json"])
    assert missing.exit_code == 1 and "no such database" in missing.output
