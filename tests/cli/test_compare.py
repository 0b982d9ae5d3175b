"""``tddp compare``: a results folder's or collection's statistics over an episode window."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from tddp.cli import app

runner = CliRunner()


def _collection(root, scores):
    """A collection with trials 0-3 of two on-line conditions, 20 episodes each."""
    (root / "experiment.yaml").write_text("conditions:\n  Base:\n  Other:\n")
    for condition, (early, late) in scores.items():
        for trial in range(4):
            episodes = [
                {
                    "index": i,
                    "status": "done",
                    "reward": early if i < 10 else late + trial,
                    "plan_seconds": 0.25,
                }
                for i in range(20)
            ]
            path = root / "trials" / condition / str(trial) / "result.json"
            path.parent.mkdir(parents=True)
            result = {
                "kind": "online",
                "condition": condition,
                "trial": trial,
                "episodes": episodes,
                "git": "abc1234",
            }
            path.write_text(json.dumps(result))
    return root


def test_compare_prints_a_markdown_table_over_the_window(tmp_path):
    folder = _collection(tmp_path, {"Base": (-0.5, 0.1), "Other": (0.2, 0.1)})
    out = runner.invoke(app, ["compare", str(folder), "--episodes", "1-10", "--markdown"])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    assert lines[0].startswith("| condition | trials | score (episodes 1-10), mean ± SE")
    assert lines[2].startswith("| Base | 4 | -0.500 ± 0.000 |  |  | 40/40 [91 %, 100 %] | 0.250")
    assert lines[3].startswith("| Other | 4 | +0.200 ± 0.000 | +0.700 [+0.700, +0.700] | 4/0 |")
    late = runner.invoke(app, ["compare", str(folder), "--markdown"])
    assert "| Other | 4 | +1.600 ± 0.645 | +0.000 [+0.000, +0.000] | 0/0 |" in late.output


def test_compare_names_what_is_wrong(tmp_path):
    folder = _collection(tmp_path, {"Base": (0.0, 0.0), "Other": (0.0, 0.0)})
    for args, message in (
        (["--episodes", "11-30"], "has 20 episodes, the window 11-30 needs 30"),
        (["--episodes", "ten"], "--episodes must be FIRST-LAST"),
        (["--baseline", "Nope"], "--baseline 'Nope': no complete trial of it"),
    ):
        out = runner.invoke(app, ["compare", str(folder), *args])
        assert out.exit_code != 0 and message in out.output, out.output
    out = runner.invoke(app, ["compare", str(tmp_path / "trials")])
    assert out.exit_code != 0 and "no experiment.json or experiment.yaml" in out.output


def test_compare_reach_counts_the_episodes_to_a_level(tmp_path):
    # Window 10, level 0.05: Base's trial t has -0.5 in episodes 1-10, then 0.1 + t, so it
    # reaches at episode 20, 14, 13, 12 (median 13.5); Other's first ten are already at
    # 0.2, so it reaches at episode 10 in every trial: 4.75 episodes earlier on average.
    folder = _collection(tmp_path, {"Base": (-0.5, 0.1), "Other": (0.2, 0.1)})
    out = runner.invoke(app, ["compare", str(folder), "--reach", "0.05", "--markdown"])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    assert lines[0].startswith("| condition | trials | reached [Wilson 95 %] | median episodes")
    assert lines[2] == "| Base | 4 | 4/4 [51 %, 100 %] | 13.5 |  |  |"
    assert lines[3].startswith("| Other | 4 | 4/4 [51 %, 100 %] | 10 | -4.8 [")
    assert lines[3].endswith("] | 4/0 |")
    assert "never does counts as 21 episodes" in out.output
    refused = runner.invoke(app, ["compare", str(folder), "--reach", "0.1", "--episodes", "1-5"])
    assert refused.exit_code != 0 and "--reach counts from the first episode" in refused.output


def test_compare_trials_keeps_the_chosen_trials_of_every_condition(tmp_path):
    # Other's late reward is 0.1 + trial: over trials 0-1 its mean is 0.6, over 2,3 it is 2.6.
    folder = _collection(tmp_path, {"Base": (0.0, 0.0), "Other": (0.0, 0.1)})
    first = runner.invoke(app, ["compare", str(folder), "--trials", "0-1", "--markdown"])
    assert first.exit_code == 0, first.output
    assert "| Base | 2 | +0.500 ± 0.500 |" in first.output
    assert "| Other | 2 | +0.600 ± 0.500 | +0.100 (no interval: 2 trials) | 2/0 |" in first.output
    last = runner.invoke(app, ["compare", str(folder), "--trials", "2,3", "--markdown"])
    assert "| Other | 2 | +2.600 ± 0.500 |" in last.output
    every = runner.invoke(app, ["compare", str(folder), "--trials", "all", "--markdown"])
    assert "| Other | 4 | +1.600 ± 0.645 |" in every.output
    for text, message in (
        ("7-9", "--trials: no complete trial of"),
        ("0-x", "--trials must be all or numbers and ranges"),
        ("3-1", "--trials must name trials 0, 1, ..."),
    ):
        out = runner.invoke(app, ["compare", str(folder), "--trials", text])
        assert out.exit_code != 0 and message in out.output, out.output
