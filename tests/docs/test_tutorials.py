"""Every code block of docs/tutorials runs: shell blocks as written, files they include.

A tutorial's ``bash`` blocks run in order, as one script, in a scratch copy of
``examples/``, with this environment's ``tddp``, ``python`` and ``pip``. A block that
shows a file (```` ```yaml title="path" ````) holds that file's text exactly, so that the
tutorial reads the same on a code host and in the built site, and names a file that
those commands use. ``pip
install -e DIR`` installs DIR for real (built by pip into a scratch ``--target`` that is
put on PYTHONPATH), so the rest of the test suite does not see the tutorial's package.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
BLOCK = re.compile(r"^```(\w*)([^\n]*)\n(.*?)^```", re.S | re.M)
TITLE = re.compile(r'title="([^"]+)"')
LANGUAGES = {"bash", "python", "yaml", "toml", "text", ""}

# `pip install -e DIR` in a tutorial installs DIR into $TUTORIAL_TARGET instead.
PRELUDE = """\
set -euo pipefail
pip() {
  if [ "$1" = install ] && [ "$2" = -e ]; then
    command python -m pip install --quiet --no-deps --target "$TUTORIAL_TARGET" "$3"
  else
    command python -m pip "$@"
  fi
}
"""


def blocks(path: Path) -> list[tuple[str, str]]:
    """``(language, code)`` of every fenced block."""
    return [(lang, code) for lang, _, code in BLOCK.findall(path.read_text())]


def shown_files(path: Path) -> list[tuple[str, str, str | None]]:
    """``(language, code, file it shows or None)`` of every fenced block."""
    out = []
    for lang, info, code in BLOCK.findall(path.read_text()):
        title = TITLE.search(info)
        out.append((lang, code, title.group(1) if title else None))
    return out


def run_tutorial(path: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    work = tmp_path / "work"
    shutil.copytree(
        ROOT / "examples",
        work / "examples",
        ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"),
    )
    target = tmp_path / "site-packages"
    target.mkdir()
    script = PRELUDE + "\n".join(code for lang, code in blocks(path) if lang == "bash")
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(target),
        "TUTORIAL_TARGET": str(target),
        "COLUMNS": "120",
    }
    done = subprocess.run(
        ["bash", "-c", script], cwd=work, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, f"{path.name} failed:\n{done.stdout}\n{done.stderr}"
    return done


def plans(stdout: str) -> list[dict]:
    """The JSON documents `tddp plan` printed, in order."""
    decoder, out, at = json.JSONDecoder(), [], 0
    while (start := stdout.find('{\n  "stage"', at)) >= 0:
        value, at = decoder.raw_decode(stdout, start)
        out.append(value)
    return out


@pytest.mark.parametrize("path", TUTORIALS, ids=lambda p: p.stem)
def test_every_block_is_run_or_used(path):
    found = shown_files(path)
    assert found, f"{path.name} has no code blocks"
    assert "--8<--" not in path.read_text(), f"{path.name}: show the code, not a snippet line"
    shell = "\n".join(code for lang, code, _ in found if lang == "bash")
    installed = re.findall(r"pip install -e (\S+)", shell)
    for lang, code, included in found:
        assert lang in LANGUAGES, f"{path.name}: a ```{lang} block is neither run nor shown"
        if lang in ("python", "yaml", "toml"):
            assert included, f"{path.name}: a ```{lang} block must show a runnable file"
        if included:
            assert (ROOT / included).is_file(), f"{path.name}: {included} does not exist"
            assert code == (ROOT / included).read_text(), (
                f"{path.name}: the block titled {included} differs from the file"
            )
            used = included in shell or any(included.startswith(d + "/") for d in installed)
            assert used, f"{path.name}: {included} is shown but no command uses it"


def test_tutorial_1_yaml_task(tmp_path):
    done = run_tutorial(ROOT / "docs/tutorials/1-yaml-task.md", tmp_path)
    assert "valid task 'slide' — 3 stages, 2 processes" in done.stdout
    assert "learning curve" in done.stdout
    # The output the tutorial shows is today's output, digit for digit.
    shown = next(
        c for lang, c in blocks(ROOT / "docs/tutorials/1-yaml-task.md") if "learning curve" in c
    )
    assert shown in done.stdout, f"the tutorial shows:\n{shown}\ntoday's output:\n{done.stdout}"
    before, after = plans(done.stdout)
    assert before["produced_by"] == "random" and before["fallback"]["from"] == "gd"
    assert after["produced_by"] == "gd" and after["fallback"] is None
    assert abs(after["actions"]["start"]["push"] - 1.5) < 0.1  # 0.6 + 0.6·1.5 = 1.5
    assert (tmp_path / "work/runs/slide-csv/episodes.csv").exists()


def test_tutorial_2_python_task(tmp_path):
    done = run_tutorial(ROOT / "docs/tutorials/2-python-task.md", tmp_path)
    lines = dict(line.split(":", 1) for line in done.stdout.splitlines() if ":" in line)
    first = float(lines["first 10 episodes"].split()[-1])
    last = float(lines["last 10 episodes"].split()[-1])
    assert last > first  # it learned
    shown = (ROOT / "docs/tutorials/2-python-task.md").read_text()
    for line in done.stdout.splitlines():
        assert line in shown, f"the page does not show the output line {line!r}"


def test_tutorial_3_model_plugin_package(tmp_path):
    done = run_tutorial(ROOT / "docs/tutorials/3-model-plugin.md", tmp_path)
    assert "friction: 7 checks passed" in done.stdout
    assert re.search(r"│ model\s+│ friction\s+│ entry point friction", done.stdout)
    assert "(tddp-friction)" in done.stdout
    assert "valid task 'slide-friction'" in done.stdout
    (plan,) = plans(done.stdout)
    assert plan["fallback"] is None and plan["produced_by"] == "gd"
    assert abs(plan["actions"]["start"]["push"] - 2.30) < 0.02
    assert list((tmp_path / "site-packages").glob("tddp_friction-*.dist-info/entry_points.txt"))


def test_tutorial_4_planner_plugin_in_an_experiment(tmp_path):
    done = run_tutorial(ROOT / "docs/tutorials/4-planner-plugin.md", tmp_path)
    assert "valid online experiment 'compare-planners' — 3 conditions × 3 trials" in done.stdout
    assert "9 trials run, 0 already complete, 0 failed" in done.stdout
    # The output the tutorial shows is today's, but for the seconds the run took.
    shown = next(
        c
        for lang, c in blocks(ROOT / "docs/tutorials/4-planner-plugin.md")
        if "score per condition" in c
    )
    seconds = re.compile(r"\(\d+\.\d s\)")
    revision = re.compile(r"at revision [0-9a-f]{12}(\+dirty)?$", re.MULTILINE)
    estimate = re.compile(
        r"at [0-9.e+-]+ s per episode (\(one episode, measured now\)): about [^;]+;"
    )

    def steady(text: str) -> str:  # but for the seconds, the estimate and the revision
        text = estimate.sub(r"at T s per episode \1: about T;", seconds.sub("(s)", text))
        return revision.sub("at revision R", text)

    assert steady(shown) in steady(done.stdout), done.stdout
    assert done.stdout.strip().endswith("cma gd zoom")
    rows = list(csv.DictReader((tmp_path / "work/runs/compare/summary.csv").open()))
    plan_seconds = {}
    for row in rows:
        assert int(row["failed"]) == 0
        plan_seconds.setdefault(row["condition"], []).append(float(row["mean_plan_seconds"]))
    assert max(plan_seconds["zoom"]) < min(plan_seconds["gd"])  # one batch per round
    assert (tmp_path / "work/runs/compare/figures/compare-planners-curves.png").stat().st_size


def test_tutorial_5_skill_graph(tmp_path):
    done = run_tutorial(ROOT / "docs/tutorials/5-skill-graph.md", tmp_path)
    assert "valid task 'two-skills' — 6 stages, 5 processes" in done.stdout
    tip, shake = plans(done.stdout)
    assert tip["selections"] == {"start": "tip"} and list(tip["actions"]) == ["tip"]
    assert abs(tip["actions"]["tip"]["angle"] - 0.1) < 0.01
    assert shake["selections"] == {"start": "shake"} and list(shake["actions"]) == ["shake"]
    assert abs(shake["actions"]["shake"]["speed"] - 1.0) < 0.01
    assert abs(shake["value"] + 0.01) < 1e-6
    shown = (ROOT / "docs/tutorials/5-skill-graph.md").read_text()
    for line in done.stdout.splitlines():
        if line.startswith("x = "):
            assert line in shown, f"the page does not show the output line {line!r}"
