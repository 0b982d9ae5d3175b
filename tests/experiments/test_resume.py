"""An experiment killed with SIGKILL and run again completes only the missing trials."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tddp.core import registry
from tddp.experiments import load_experiment, run_experiment

HERE = Path(__file__).parent
PLUGINS = HERE / "slow_plugins.py"


def complete(directory: Path) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for p in directory.glob("trials/*/*/result.json")}


def test_sigkill_then_resume_runs_only_missing_trials(tmp_path):
    out = tmp_path / "run"
    command = [
        sys.executable, "-m", "tddp.cli", "experiment", str(HERE / "data" / "slow.yaml"),
        "--out", str(out), "--workers", "1", "--no-plot", "--quiet", "--plugins", str(PLUGINS),
    ]  # fmt: skip
    process = subprocess.Popen(command, start_new_session=True, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while len(complete(out)) < 2 and time.monotonic() < deadline:
        assert process.poll() is None, process.stderr.read().decode()
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)  # the runner and its worker, mid-trial
    process.wait()
    before = complete(out)
    assert 2 <= len(before) < 6
    registry.load_module(str(PLUGINS))
    experiment = load_experiment(HERE / "data" / "slow.yaml")
    report = run_experiment(
        experiment, out, {"plugin": "local", "workers": 1}, plugins=[str(PLUGINS)], progress=False
    )
    assert not report.failed
    assert len(report.skipped) == len(before)
    assert len(report.ran) == 6 - len(before)
    after = complete(out)
    assert len(after) == 6
    assert {p: after[p] for p in before} == before  # complete trials were not redone
    # The resumed results equal those of an uninterrupted run.
    fresh = tmp_path / "fresh"
    run_experiment(experiment, fresh, {"plugin": "local", "workers": 0}, progress=False)
    for path in after:
        resumed = json.loads(path.read_text())
        clean = json.loads((fresh / path.relative_to(out)).read_text())
        assert [e["reward"] for e in resumed["episodes"]] == [
            e["reward"] for e in clean["episodes"]
        ]
    rows = (out / "summary.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 6
