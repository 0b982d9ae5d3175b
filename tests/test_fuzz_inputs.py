"""A reduced run of bench/fuzz_inputs.py's ``numbers`` and ``paths`` families: every case
ends in a valid result or a clean refusal (exit 1 or 2 with a message, no traceback),
none hangs (30 s per command) and none exceeds 3 GB of address space.

The full run is ``python bench/fuzz.py --numbers 300 --paths 150`` (bench/results/).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import fuzz_inputs  # noqa: E402

# Runs each command in one process (tddp imported once), each under an alarm, with its
# output in its own file; prints one JSON line per command: exit code and output.
DRIVER = """
import json, os, resource, signal, sys, traceback
resource.setrlimit(resource.RLIMIT_AS, (3 * 1024**3, 3 * 1024**3))
from tddp.cli import main

def hung(*_):
    raise TimeoutError("hung")

signal.signal(signal.SIGALRM, hung)
listing, logs = sys.argv[1], sys.argv[2]
for n, argv in enumerate(json.load(open(listing))):
    log = f"{logs}/{n}.txt"
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 1); os.dup2(fd, 2)
    code = None
    signal.alarm(30)
    try:
        sys.argv = ["tddp", *argv]
        main()
        code = 0
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
    except TimeoutError:
        code = "hang"
    except BaseException:
        traceback.print_exc()
        code = "traceback"
    finally:
        signal.alarm(0)
        sys.stdout.flush(); sys.stderr.flush()
        os.dup2(saved[0], 1); os.dup2(saved[1], 2); os.close(fd)
    print(json.dumps({"argv": argv[:3], "code": code, "output": open(log).read()[-2000:]}))
"""


@pytest.fixture(scope="module")
def bases(tmp_path_factory):
    return {"results": fuzz_inputs.results(tmp_path_factory.mktemp("results"))}


def _cases(family, count, bases, root: Path, seed: int):
    rng = np.random.default_rng(seed)
    make = fuzz_inputs.numbers_case if family == "numbers" else fuzz_inputs.paths_case
    out, i = [], 0
    while len(out) < count:
        work = root / f"{family}-{i}"
        work.mkdir()
        label, commands, _, _ = make(rng, i, work, bases)
        i += 1
        if ":million" in label or ":address" in label:
            continue  # 4 MB arguments (no exec takes them) and a 5 s wait: the bench's
        out += [(label, argv) for argv in commands]
    return out


@pytest.mark.parametrize(("family", "seed"), [("numbers", 8), ("paths", 4)])
def test_hostile_inputs_end_cleanly(family, seed, bases, tmp_path):
    cases = _cases(family, 24, bases, tmp_path, seed)
    listing = tmp_path / "argv.json"
    listing.write_text(json.dumps([argv for _, argv in cases]))
    logs = tmp_path / "logs"
    logs.mkdir()
    done = subprocess.run(
        [sys.executable, "-c", DRIVER, str(listing), str(logs)],
        capture_output=True,
        text=True,
        timeout=1800,
        cwd=tmp_path,
        env={**os.environ, "TDDP_REPRODUCIBLE": "0"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert len(results) == len(cases)
    bad = [
        (label, r["code"], r["output"][-400:])
        for (label, _), r in zip(cases, results, strict=True)
        if r["code"] not in (0, 1, 2)
        or "Traceback" in r["output"]
        or (r["code"] != 0 and not r["output"].strip())
    ]
    assert not bad, bad
