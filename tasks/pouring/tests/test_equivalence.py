"""The new scene (v2) against the old one (v1) on 40 random-action seeds: the checks of
bench/pouring_equivalence.py (paired mean reward difference, two-sample tests, push, spill
and end-reason rates) with wider criteria than the benchmark's 200 seeds, and a
deliberately different scene (balls of restitution 0.3 instead of 0.7) that fails them.

The old scene's outcomes are stored (``data/v1-random-outcomes.json``: outcomes of
``bench/pouring_equivalence.py``'s v1 runs, seeds as listed there): v1 is deterministic,
and two of its episodes are re-run here to show that the stored ones are still its
outcomes.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from tddp_pouring import PouringEpisode

ROOT = Path(__file__).resolve().parents[3]
REFERENCE = Path(__file__).with_name("data") / "v1-random-outcomes.json"
SEEDS = 40
TOLERANCE = 0.05  # the benchmark's is 0.02 over 200 seeds
ALPHA = 0.01  # the benchmark's is 0.05


def _bench():
    sys.path.insert(0, str(ROOT / "bench"))
    spec = importlib.util.spec_from_file_location(
        "pouring_equivalence", ROOT / "bench" / "pouring_equivalence.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    return _bench()


@pytest.fixture(scope="module")
def old():
    outcomes = json.loads(REFERENCE.read_text())["outcomes"][:SEEDS]
    assert len(outcomes) == SEEDS
    return outcomes


def _seeds(old) -> list[int]:
    return [r["seed"] for r in old]


def _failed(rows) -> list[str]:
    return [f"{r['check']}: {r.get('value') or (r.get('old'), r.get('new'))}" for r in rows
            if not r["passed"]]  # fmt: skip


def test_the_stored_outcomes_are_the_old_scenes(bench, old):
    episode = PouringEpisode(record=False, version="v1")
    stored_by_seed = {r["seed"]: r for r in old}
    for row in bench.random_episodes(episode, _seeds(old)[:2]):
        stored = stored_by_seed[row["seed"]]
        assert (row["h_g"], row["pour_x"], row["pour_z"]) == (
            stored["h_g"], stored["pour_x"], stored["pour_z"]
        )  # fmt: skip
        assert row["reward"] == stored["reward"], row["seed"]
        assert row["end"] == stored["end"]


def test_the_new_scene_is_equivalent_on_40_seeds(bench, old):
    new = bench.random_episodes(PouringEpisode(record=False, version="v2"), _seeds(old))
    rows = bench.compare(old, new, tolerance=TOLERANCE, alpha=ALPHA)
    assert not _failed(rows), _failed(rows)


def test_a_different_scene_fails_the_same_checks(bench, old):
    episode = PouringEpisode(record=False, version="v2", material="less_bouncy")
    new = bench.random_episodes(episode, _seeds(old))
    rows = bench.compare(old, new, tolerance=TOLERANCE, alpha=ALPHA)
    assert _failed(rows), "restitution 0.3 instead of 0.7 passed as equivalent"
