"""The reproducible mode (issue 27.1): `tddp learn` pins the platform's arithmetic.

Other machines are simulated by forcing what their libraries would pick for their CPU
(OpenBLAS's core type, numpy's SIMD loops, numba's target); with the mode, the rewards are
bit-identical whatever is forced. bench/reproducible.py runs the longer comparison, with
the mode off too (there the rewards of this machine differ from episode 5 or 14).
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tddp.core import reproducible

ROOT = Path(__file__).parents[2]
SLIDE = ROOT / "examples" / "tutorial-1" / "slide.yaml"  # two LWR processes
LEARN_TASK = ROOT / "tests" / "data" / "learn-task.yaml"

MACHINES = [
    {},
    {"OPENBLAS_CORETYPE": "Sandybridge"},
    {
        "OPENBLAS_CORETYPE": "Nehalem",
        "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
        "NUMBA_CPU_NAME": "nehalem",
        "NUMBA_CPU_FEATURES": "",
    },
]

DUMP = """
import json, os, sys
import numpy
from tddp.core import reproducible
with open(os.environ["TDDP_TEST_DUMP"], "w") as out:
    json.dump({"environ": dict(os.environ), "platform": reproducible.describe()}, out)
"""

needs_the_level = pytest.mark.skipif(
    reproducible.supported() is not None, reason=str(reproducible.supported())
)


def clean_environment(**extra) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in reproducible.ENVIRONMENT}
    env.pop("XLA_FLAGS", None)
    env.pop(reproducible.SWITCH, None)
    return {**env, **extra}


def tddp(*args, env) -> subprocess.CompletedProcess:
    done = subprocess.run(
        [sys.executable, "-m", "tddp.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done


def rewards(db: Path) -> list:
    with sqlite3.connect(db) as connection:
        query = "SELECT total_reward FROM episodes ORDER BY episode_index"
        return [row[0] for row in connection.execute(query)]


def test_pinned_environment_sets_every_variable_and_keeps_the_users_xla_flags():
    env = reproducible.pinned_environment({"XLA_FLAGS": "--xla_dump_to=/tmp/x", "HOME": "/h"})
    assert env["HOME"] == "/h"
    for name, value in reproducible.ENVIRONMENT.items():
        assert env[name] == value
    assert env["XLA_FLAGS"].split() == ["--xla_dump_to=/tmp/x", *reproducible.XLA]
    assert reproducible.is_pinned(env)
    assert not reproducible.is_pinned({**env, "OPENBLAS_CORETYPE": "SkylakeX"})
    assert not reproducible.is_pinned({k: v for k, v in env.items() if k != "XLA_FLAGS"})


def test_the_switch_turns_the_mode_off():
    assert reproducible.wanted({})
    assert reproducible.wanted({"TDDP_REPRODUCIBLE": "1"})
    for off in ("0", "off", "false", "No"):
        assert not reproducible.wanted({"TDDP_REPRODUCIBLE": off})


@needs_the_level
def test_learn_runs_pinned_and_validate_does_not(tmp_path):
    plugin = tmp_path / "dump.py"
    plugin.write_text(textwrap.dedent(DUMP))
    dump = tmp_path / "dump.json"
    env = clean_environment(TDDP_TEST_DUMP=str(dump), OPENBLAS_CORETYPE="Sandybridge")
    db = tmp_path / "run.sqlite"
    tddp("learn", LEARN_TASK, "-n", "1", "--db", db, "--quiet", "--plugins", plugin, env=env)
    seen = json.loads(dump.read_text())
    assert reproducible.is_pinned(seen["environ"])
    assert seen["platform"]["reproducible_mode"] == "on"
    assert seen["platform"]["blas"]["coretype"] in (None, "Haswell")  # not Sandybridge
    tddp("validate", LEARN_TASK, "--plugins", plugin, env=env)
    assert json.loads(dump.read_text())["environ"]["OPENBLAS_CORETYPE"] == "Sandybridge"
    off = {**env, "TDDP_REPRODUCIBLE": "0"}
    tddp("learn", LEARN_TASK, "-n", "2", "--db", db, "--quiet", "--plugins", plugin, env=off)
    seen = json.loads(dump.read_text())
    assert seen["platform"]["reproducible_mode"] == "partly"  # the forced core type only
    assert "NUMBA_CPU_NAME" not in seen["environ"]


@needs_the_level
def test_with_the_mode_an_lwr_task_gives_the_same_rewards_on_every_simulated_machine(tmp_path):
    runs = []
    for number, machine in enumerate(MACHINES):
        db = tmp_path / f"machine-{number}.sqlite"
        tddp("learn", SLIDE, "-n", "15", "--db", db, "--quiet", env=clean_environment(**machine))
        runs.append(rewards(db))
    assert len(runs[0]) == 15 and all(r is not None for r in runs[0])
    assert runs[1] == runs[0]
    assert runs[2] == runs[0]
