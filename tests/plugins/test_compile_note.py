"""The first use of the compiled LWR kernels says that it compiles (a ~10 s pause).

The note comes when the kernels are first called (the models' first prediction, after
a few episodes), not at the first update, so that it is followed by the pause.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]
# progress=None: one log line per episode on stderr (not a terminal), in order with the note.
RUN = "import tddp; task = tddp.load_task(%r); tddp.learn(task, 5, %r, progress=None)"
NOTE = "compiling the kernels of the lwr model"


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
        notes.append(done.stderr.count(NOTE))
        if run == 0:
            # No model predicts in the first episode: the note follows its line.
            first_episode = done.stderr.find("episode 1/5 ")
            assert 0 <= first_episode < done.stderr.find(NOTE), done.stderr
    assert notes == [1, 0]
