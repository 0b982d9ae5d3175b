"""`tddp learn`'s final table judged (issue 27.1): last 10, failures, what the task declares."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import tddp
from tddp.cli import app
from tddp.cli.tasks import verdict

ROOT = Path(__file__).parents[2]
LEARN = ROOT / "tests" / "data" / "learn-task.yaml"
ST5 = ROOT / "tasks" / "pouring" / "st5.yaml"
runner = CliRunner()


def spec_with(**fields) -> tddp.TaskSpec:
    spec = yaml.safe_load(LEARN.read_text())
    return tddp.load_task({**spec, **fields}).spec


def test_the_verdict_judges_the_last_ten_and_names_what_the_task_declares():
    rewards = [-0.5] * 5 + [0.1, -0.2, 0.3, -0.1, 0.2, 0.05, -0.3, 0.1, 0.2, 0.0]
    reference = {
        "reachable": 0.35,
        "reachable_note": "flow control stops at 0.3",
        "learned": 0.063,
        "learned_failures": 0.49,
        "learned_note": "docs/results.md",
    }
    lines = verdict(rewards, spec_with(best_reward=0.55, reward_reference=reference))
    assert lines == [
        "last 10 episodes (6-15): mean reward +0.035, 3 of 10 failed (reward < 0; "
        "95 % Wilson interval 11-60 %)",
        "compare with:",
        "  best possible: 0.55",
        "  reachable: about 0.35 (flow control stops at 0.3)",
        "  a learned run: +0.063 over its last 10 episodes, 49 % failed (docs/results.md)",
    ]


def test_a_task_that_declares_nothing_gets_no_comparison_line():
    lines = verdict([0.1, -0.1, 0.2], spec_with())
    assert lines == [
        "last 3 episodes (1-3): mean reward +0.06667, 1 of 3 failed (reward < 0; "
        "95 % Wilson interval 6-79 %)"
    ]


def test_the_pouring_task_declares_its_reachable_reward_and_a_learned_score():
    reference = tddp.load_task(ST5).spec.reward_reference
    assert reference.reachable == pytest.approx(0.35)
    assert reference.learned == pytest.approx(0.063)
    assert reference.learned_failures == pytest.approx(0.49)
    assert "docs/results.md" in reference.learned_note
    results = (ROOT / "docs" / "results.md").read_text()
    assert "| Sum/Grad | 10 | +0.063 ± 0.035 |" in results and "49/100" in results


@pytest.mark.parametrize(
    ("reference", "message"),
    [
        ({"reachable": 0.7}, "reward_reference.reachable 0.7 exceeds best_reward 0.55"),
        ({"reachable": ".nan"}, "reward_reference.reachable"),
        ({"learned_failures": 1.5}, "reward_reference.learned_failures"),
        ({"reachabel": 0.3}, "reachabel"),
    ],
)
def test_a_wrong_reference_is_refused_with_its_field(tmp_path, reference, message):
    spec = yaml.safe_load(LEARN.read_text())
    spec.update(best_reward=0.55, reward_reference=reference)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(spec).replace("'.nan'", ".nan"))
    result = runner.invoke(app, ["validate", str(path)])
    assert result.exit_code == 1
    assert message in result.output


def test_the_reference_leaves_the_task_hash_alone():
    plain = tddp.load_task(LEARN).hash
    spec = yaml.safe_load(LEARN.read_text())
    assert tddp.load_task({**spec, "reward_reference": {"reachable": 0.2}}).hash == plain


def test_learn_prints_the_verdict_under_its_table(tmp_path):
    db = tmp_path / "run.sqlite"
    result = runner.invoke(app, ["learn", str(LEARN), "-n", "3", "--db", str(db)])
    assert result.exit_code == 0, result.output
    table_end = result.output.index("└")
    assert result.output.index("last 3 episodes (1-3): mean reward") > table_end
