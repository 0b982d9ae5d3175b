"""`tddp plot` rebuilds a trial's task with the plugin modules the trial imported."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from tddp.cli import app

ROOT = Path(__file__).parents[2]
ZOOM = ROOT / "examples" / "tutorial-4" / "zoom.py"
SLIDE = ROOT / "examples" / "tutorial-1" / "slide.yaml"

EXPERIMENT = f"""\
name: zoom-only
task: {SLIDE}
kind: online
trials: 1
online: {{episodes: 4}}
conditions:
  zoom: {{planner: {{plugin: zoom, points: 5}}}}
executor: {{plugin: local, workers: 0}}
plots: {{window: 2}}
"""


def _tddp(*args: str) -> subprocess.CompletedProcess:
    code = "import sys; from tddp.cli import main; sys.argv = ['tddp', *sys.argv[1:]]; main()"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300
    )


def test_plot_needs_no_plugins_option_and_names_the_task_file(tmp_path):
    path = tmp_path / "zoom.yaml"
    path.write_text(EXPERIMENT)
    out = tmp_path / "out"
    done = CliRunner().invoke(
        app, ["experiment", str(path), "--out", str(out), "--no-plot", "--plugins", str(ZOOM)]
    )
    assert done.exit_code == 0, done.output
    # A fresh process: zoom is registered only by the recorded plugin module.
    plotted = _tddp("plot", str(out))
    assert plotted.returncode == 0, plotted.stderr
    assert "zoom-only-curves.png" in plotted.stdout
    moved = tmp_path / "moved.py"
    # With the recorded module gone, the error names the task file, not a placeholder.
    results = list(out.rglob("result.json"))
    assert results
    for result in results:
        text = result.read_text().replace(str(ZOOM.resolve()), str(moved))
        result.write_text(text)
    failed = _tddp("plot", str(out))
    assert failed.returncode == 1
    assert "<task>" not in failed.stderr and str(SLIDE) in failed.stderr
    assert "unknown planner plugin 'zoom'" in failed.stderr and "--plugins" in failed.stderr
