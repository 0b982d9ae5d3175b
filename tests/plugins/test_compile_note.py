"""The first use of the compiled LWR kernels says that it compiles (a ~10 s pause)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]
RUN = "import tddp; task = tddp.load_task(%r); tddp.learn(task, 5, %r, progress=False)"


def test_a_cold_cache_is_announced_once_and_a_warm_one_not(tmp_path):
    slide = str(ROOT / "examples" / "tutorial-1" / "slide.yaml")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    notes = []
    for run in range(2):
        done = subprocess.run(
            [sys.executable, "-c", RUN % (slide, str(tmp_path / f"run{run}.sqlite"))],
            capture_output=True, text=True, env=env, timeout=300,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        notes.append(done.stderr.count("compiling the kernels of the lwr model"))
    assert notes == [1, 0]
