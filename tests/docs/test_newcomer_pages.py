"""What the first pages tell a newcomer is true: the tutorial count and links, tutorial
1's error line and export tables, and where `tddp.learn` reports its episodes."""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

import tddp
from tddp.cli import app

ROOT = Path(__file__).parents[2]
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
NUMBERS = {3: "three", 4: "four", 5: "five", 6: "six", 7: "seven"}


def test_the_index_links_every_tutorial_and_the_counts_are_right():
    index = (ROOT / "docs" / "index.md").read_text()
    for path in TUTORIALS:
        assert f"(tutorials/{path.name})" in index, f"docs/index.md does not link {path.name}"
    count = NUMBERS[len(TUTORIALS)]
    for page in (ROOT / "README.md", ROOT / "docs" / "index.md"):
        said = re.findall(r"\b(\w+) tutorials\b", page.read_text())
        wrong = [w for w in said if w in NUMBERS.values() and w != count]
        assert not wrong, f"{page.name} says {wrong[0]} tutorials; there are {count}"


def test_tutorial_1_shows_the_error_validate_gives(tmp_path, monkeypatch):
    page = (ROOT / "docs/tutorials/1-yaml-task.md").read_text()
    (shown,) = re.findall(r"```text\n(slide\.yaml:\d+: .*?)\n```", page)
    source = (ROOT / "examples/tutorial-1/slide.yaml").read_text()
    assert "push: [0.0, 2.0]" in source and "`push: [2.0, 0.0]`" in page
    (tmp_path / "slide.yaml").write_text(source.replace("push: [0.0, 2.0]", "push: [2.0, 0.0]"))
    monkeypatch.chdir(tmp_path)
    outcome = CliRunner().invoke(app, ["validate", "slide.yaml"])
    assert outcome.exit_code == 1
    assert shown in outcome.output.splitlines(), (shown, outcome.output)


def test_tutorial_1_names_every_table_export_writes(tmp_path):
    page = (ROOT / "docs/tutorials/1-yaml-task.md").read_text()
    (listed,) = re.findall(r"one CSV file per table \(([^)]*)\)", page)
    task = tddp.load_task(ROOT / "examples/tutorial-1/slide.yaml")
    tddp.learn(task, episodes=1, database=tmp_path / "slide.sqlite", seed=0, progress=False)
    outcome = CliRunner().invoke(
        app, ["export", str(tmp_path / "slide.sqlite"), "--csv", str(tmp_path / "csv")]
    )
    assert outcome.exit_code == 0, outcome.output
    written = sorted(p.stem for p in (tmp_path / "csv").glob("*.csv"))
    assert sorted(t.strip() for t in listed.split(",")) == written


def test_learn_reports_its_episodes_on_stderr_as_tutorial_2_says(tmp_path, capfd):
    page = (ROOT / "docs/tutorials/2-python-task.md").read_text()
    assert "stderr" in page and "progress=False" in page
    task = tddp.load_task(ROOT / "examples/tutorial-1/slide.yaml")
    tddp.learn(task, episodes=2, database=tmp_path / "a.sqlite", seed=0)
    out, err = capfd.readouterr()
    assert "episode 1/2" in err and "episode 1/2" not in out
    tddp.learn(task, episodes=3, database=tmp_path / "a.sqlite", seed=0, progress=False)
    out, err = capfd.readouterr()
    assert "episode 3/3" not in err + out


def test_no_plugin_description_doubles_a_word():
    outcome = CliRunner().invoke(app, ["plugins"])
    assert outcome.exit_code == 0 and "random" in outcome.output
    doubled = re.findall(r"\b(\w+) \1\b", outcome.output, flags=re.IGNORECASE)
    assert not doubled, f"`tddp plugins` repeats {doubled}"


def test_the_compile_note_and_the_docs_state_one_measured_range():
    import inspect

    from tddp.plugins.models import compiled

    note = re.search(r"on first use \(([^,]*), ", inspect.getsource(compiled.announce_compilation))
    assert note is not None and note.group(1) == "10–30 s"  # bench/lwr_compile.py
    for page in ("lwr.md", "getting-started.md"):
        text = " ".join((ROOT / "docs" / page).read_text().split())
        assert "pause of 10–30 s" in text, f"docs/{page} states another compile pause"
