"""What tddp prints says what it means: reward scale, windows, fallbacks, surprises."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from typer.testing import CliRunner

import tddp
from tddp.cli import app
from tddp.core.errors import TddpError
from tddp.reporting import reward_scale, window

ROOT = Path(__file__).parents[2]
LEARN = ROOT / "tests" / "data" / "learn-task.yaml"
SLIDE = ROOT / "examples" / "tutorial-1" / "slide.yaml"
runner = CliRunner()


def test_reward_scale_names_the_best_value_when_declared():
    assert "best possible 0.55" in reward_scale(0.55)
    assert "declares no best" in reward_scale(None)
    st5 = ROOT / "tasks" / "pouring" / "st5.yaml"
    assert tddp.load_task(st5).spec.best_reward == pytest.approx(0.55)


def test_best_reward_leaves_the_task_hash_alone(tmp_path):
    text = LEARN.read_text()
    with_best = tmp_path / "best.yaml"
    with_best.write_text(text.replace("name: learn-lwr\n", "name: learn-lwr\nbest_reward: 0.0\n"))
    assert tddp.load_task(with_best).hash == tddp.load_task(LEARN).hash


def test_windows_say_which_episodes_they_cover():
    assert window(5, first=True) == "1-5" and window(5, first=False) == "1-5"
    assert window(25, first=True) == "1-10" and window(25, first=False) == "16-25"
    assert window(0, first=True) == "-"


def test_learn_table_states_the_reward_scale(tmp_path):
    done = runner.invoke(app, ["learn", str(LEARN), "-n", "3", "--db", str(tmp_path / "a.sqlite")])
    assert done.exit_code == 0, done.output
    assert "total reward per episode: higher is better" in done.output


def test_plan_json_says_why_it_fell_back_to_random():
    cold = runner.invoke(app, ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}'])
    plan = json.loads(cold.stdout)
    assert plan["produced_by"] == "random" and plan["fallback"]["from"] == "random"
    reason = plan["fallback"]["reason"]
    assert reason.startswith("the learned models of start->middle and middle->end cannot predict")
    assert "planner" not in plan and "random_fallback" not in plan  # one way to say it


def test_plan_json_names_the_planner_it_fell_back_from(tmp_path):
    gd = tmp_path / "gd.yaml"
    gd.write_text(
        LEARN.read_text().replace("planner: {plugin: random, samples: 64}", "planner: {plugin: gd}")
    )
    cold = json.loads(
        runner.invoke(app, ["plan", str(gd), "-s", "start", "--state", '{"p": 0.1}']).stdout
    )
    assert cold["produced_by"] == "random" and cold["fallback"]["from"] == "gd"
    assert cold["value"] is None


def test_plan_json_names_every_model_that_cannot_predict_yet():
    st5 = ROOT / "tasks" / "pouring" / "st5.yaml"
    state = '{"rcv_x": 0.7, "rcv_y": 0.0}'
    cold = json.loads(runner.invoke(app, ["plan", str(st5), "-s", "x0", "--state", state]).stdout)
    assert cold["fallback"]["reason"].startswith(
        "the learned models of x0->x1, x1->x2, x2->x3 and x3->x4 cannot predict yet"
    )


def test_plan_json_of_an_empty_plan_names_no_planner():
    # No stage from `end` on has an action: nothing was planned, nothing fell back.
    done = runner.invoke(app, ["plan", str(LEARN), "-s", "end", "--state", '{"r": 0.1}'])
    plan = json.loads(done.stdout)
    assert plan["actions"] == {} and plan["produced_by"] is None and plan["fallback"] is None


def test_a_state_outside_the_bounds_is_warned_about():
    far = runner.invoke(app, ["plan", str(SLIDE), "-s", "start", "--state", '{"x": 9}'])
    assert far.exit_code == 0
    assert "outside the task's bounds" in far.stderr and "x=9 outside [0, 1]" in far.stderr
    near = runner.invoke(app, ["plan", str(SLIDE), "-s", "start", "--state", '{"x": 0.5}'])
    assert "outside" not in near.stderr


def test_learn_on_a_full_database_says_so(tmp_path, caplog):
    task, db = tddp.load_task(LEARN), tmp_path / "run.sqlite"
    tddp.learn(task, 3, db, progress=False)
    with caplog.at_level(logging.WARNING, logger="tddp.learn"):
        again = tddp.learn(tddp.load_task(LEARN), 3, db, progress=False)
    assert again.skipped == 3 and not again.episodes
    assert "nothing to run" in caplog.text and "ask for more episodes" in caplog.text
    assert "nothing to run" in repr(again) and "skipped=3" in repr(again)
    more = tddp.learn(tddp.load_task(LEARN), 4, db, progress=False)
    assert "note" not in repr(more) and len(more.episodes) == 1


def test_learn_on_a_full_database_warns_in_the_command_lines_words(tmp_path):
    # A dependency may configure the root logger (absl, imported with the pouring
    # plugin, does): the warning is still one plain line, not also WARNING:tddp.learn:...
    import io

    root, seen = logging.getLogger(), io.StringIO()
    handler = logging.StreamHandler(seen)
    handler.setFormatter(logging.Formatter("%(levelname)s:%(name)s:%(message)s"))
    root.addHandler(handler)
    try:
        args = ["learn", str(LEARN), "-n", "2", "--db", str(tmp_path / "a.sqlite"), "-q"]
        assert runner.invoke(app, args).exit_code == 0
        again = runner.invoke(app, args)
    finally:
        root.removeHandler(handler)
    assert again.exit_code == 0, again.output
    assert "warning: nothing to run: " in again.stderr and "ask for more episodes" in again.stderr
    assert "WARNING" not in again.stderr and not seen.getvalue()
    assert logging.getLogger("tddp").propagate and not logging.getLogger("tddp").handlers


def test_resuming_with_another_seed_is_refused_with_how_to_start_afresh(tmp_path):
    db = tmp_path / "run.sqlite"
    tddp.learn(tddp.load_task(LEARN), 2, db, seed=1, progress=False)
    with pytest.raises(TddpError, match="another root seed.*start afresh"):
        tddp.learn(tddp.load_task(LEARN), 4, db, seed=2, progress=False)
    assert len(tddp.learn(tddp.load_task(LEARN), 3, db, seed=1, progress=False).episodes) == 1


def test_piped_output_is_not_wrapped():
    listed = runner.invoke(app, ["plugins"])
    lines = listed.stdout.splitlines()
    assert any(len(line) > 100 for line in lines)
    assert "``" not in listed.stdout
    valid = runner.invoke(app, ["validate", str(LEARN)])
    assert valid.stdout.count("\n") == 1 and "3 stages" in valid.stdout


EXPERIMENT = """\
name: two-trials
task: {task}
kind: online
trials: {trials}
online: {{episodes: 3}}
conditions:
  a:
  b: {{planner: {{samples: 8}}}}
"""


def test_experiment_ends_with_mean_and_se_per_condition_and_warns_below_3_trials(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text(EXPERIMENT.format(trials=2, task=LEARN))
    done = runner.invoke(
        app, ["experiment", str(path), "--out", str(tmp_path / "out"), "--no-plot", "-q"]
    )
    assert done.exit_code == 0, done.output
    assert "score per condition" in done.stdout and "mean score ± SE" in done.stdout
    assert "difference from a [95 % CI]" in done.stdout
    assert "score = a trial's mean total reward over its last 10 episodes" in done.stdout
    assert "fewer than 3 the conditions cannot be compared" in done.stderr


def test_experiment_progress_defines_the_score_before_its_first_trial_line(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text(EXPERIMENT.format(trials=1, task=LEARN))
    done = runner.invoke(
        app, ["experiment", str(path), "--out", str(tmp_path / "out"), "--no-plot"]
    )
    assert done.exit_code == 0, done.output
    meaning = "score = a trial's mean total reward over its last 10 episodes"
    first_trial = done.stderr.index("trial 1/2: ")
    assert " score " in done.stderr[first_trial:]
    assert 0 <= done.stderr.find(meaning) < first_trial, done.stderr
    assert done.stderr.count(meaning) == 1


def test_export_leaves_no_wal_files(tmp_path):
    db = tmp_path / "run.sqlite"
    tddp.learn(tddp.load_task(LEARN), 2, db, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.sqlite"]
    done = runner.invoke(app, ["export", str(db), "--json", str(tmp_path / "out.json")])
    assert done.exit_code == 0, done.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "run.sqlite"]


def test_plan_json_states_the_units_the_task_declares(tmp_path):
    path = tmp_path / "units.yaml"
    path.write_text(
        LEARN.read_text().replace(
            "    action: {u: [-1.0, 1.0]}\n",
            "    action: {u: [-1.0, 1.0]}\n    units: {p: m, u: N}\n",
        )
    )
    plan = json.loads(
        runner.invoke(app, ["plan", str(path), "-s", "start", "--state", '{"p": 0.1}']).stdout
    )
    assert plan["units"] == {"start": {"u": "N"}}
    bare = json.loads(
        runner.invoke(app, ["plan", str(LEARN), "-s", "start", "--state", '{"p": 0.1}']).stdout
    )
    assert bare["units"] == {}
