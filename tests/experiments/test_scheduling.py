"""`Executor.map_after`: items start after what they depend on, in list order, and
per-trial model databases learned once for every condition of the trial."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tddp.core import registry
from tddp.core.database import Database
from tddp.experiments import load_experiment, run_experiment
from tddp.experiments.items import plan_items
from tddp.experiments.run import schedule
from tddp.plugins.executors.base import Executor, Outcome

DATA = Path(__file__).parent / "data"


def stamped(item):
    """Sleep ``item[1]`` s, fail when told; return (name, start, end) in wall time."""
    name, pause, fail = item
    start = time.time()
    time.sleep(pause)
    if fail:
        raise RuntimeError(f"{name} failed")
    return name, start, time.time()


ITEMS = [("m0", 0.3, False), ("m1", 0.1, False), ("a", 0.05, False), ("b", 0.05, False),
         ("c", 0.05, False), ("bad", 0.0, True), ("after-bad", 0.0, False)]  # fmt: skip
AFTER = [[], [], [0], [0, 1], [1], [], [5]]


def check(outcomes: dict[int, Outcome]) -> None:
    assert sorted(outcomes) == list(range(len(ITEMS)))
    assert "bad failed" in outcomes[5].error
    assert outcomes[6].error.startswith("not run") and outcomes[6].value is None
    ends = {o.value[0]: o.value[2] for o in outcomes.values() if o.error is None}
    starts = {o.value[0]: o.value[1] for o in outcomes.values() if o.error is None}
    for index, deps in enumerate(AFTER):
        name = ITEMS[index][0]
        if name in starts:
            assert all(starts[name] >= ends[ITEMS[d][0]] for d in deps), (name, deps)


@pytest.mark.parametrize("plugin, workers", [("local", 0), ("local", 2), ("dask", 2), ("ray", 2)])
def test_map_after_respects_dependencies_and_failures(plugin, workers):
    library = pytest.importorskip({"local": "json", "dask": "distributed", "ray": "ray"}[plugin])
    if plugin == "ray":  # its workers cannot import this test module: send `stamped` itself
        library.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with registry.make("executor", {"plugin": plugin, "workers": workers}) as pool:
        outcomes = {o.index: o for o in pool.map_after(stamped, ITEMS, AFTER)}
    check(outcomes)


def handshake(item):
    """m0 returns only once c has started; the others mark that they ran."""
    name, folder = item
    folder = Path(folder)
    if name == "m0":
        deadline = time.monotonic() + 120
        while not (folder / "c").exists():
            if time.monotonic() > deadline:
                raise RuntimeError("c did not start while m0 ran")
            time.sleep(0.01)
    (folder / name).touch()
    return name


def test_map_after_with_two_workers_starts_ready_items_before_later_ones(tmp_path):
    # c waits for m1 only: it must start while m0 still runs (m0 waits for it), so
    # nothing is held back until every model set is done.
    items = [(name, str(tmp_path)) for name in ("m0", "m1", "a", "b", "c")]
    with registry.make("executor", {"plugin": "local", "workers": 2}) as pool:
        outcomes = {o.index: o for o in pool.map_after(handshake, items, AFTER[:5])}
    assert all(o.error is None for o in outcomes.values()), outcomes
    assert {o.value for o in outcomes.values()} == {"m0", "m1", "a", "b", "c"}


class MapOnly(Executor):
    """A plugin that implements `map` only: `map_after` runs in waves."""

    def map(self, function, items):
        for index, item in enumerate(items):
            try:
                yield Outcome(index, function(item))
            except Exception as error:
                yield Outcome(index, error=repr(error))


def test_map_after_of_a_map_only_plugin_runs_in_waves():
    outcomes = {o.index: o for o in MapOnly(Executor.Config()).map_after(stamped, ITEMS, AFTER)}
    check(outcomes)


def test_map_after_refuses_bad_dependencies():
    pool = MapOnly(Executor.Config())
    with pytest.raises(ValueError, match="after has 1 entries for 2 items"):
        list(pool.map_after(stamped, ITEMS[:2], [[]]))
    with pytest.raises(ValueError, match="depends on"):
        list(pool.map_after(stamped, ITEMS[:2], [[0], []]))


# -- per-trial model databases ---------------------------------------------------------
def per_trial_file(tmp_path) -> Path:
    text = (
        (DATA / "offline.yaml")
        .read_text()
        .replace("../../data/", str(DATA.parent.parent / "data") + "/")
    )
    text = text.replace("test_episodes: 2", "test_episodes: 1\n  shared_models: false")
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    return path


def random_episodes(directory: Path) -> dict[str, int]:
    out = {}
    for path in sorted(directory.rglob("*.sqlite")):
        if path.name == "db.sqlite":
            continue
        with Database(path, readonly=True) as database:
            out[str(path.relative_to(directory))] = len(database.episodes())
    return out


def samples(path: Path) -> list[np.ndarray]:
    """Every episode's observed states and actions, one vector per episode."""
    out = []
    with Database(path, readonly=True) as database:
        for row in database.episodes():
            parts = []
            for obs in database.observations(row.id).values():
                parts.append(np.asarray(obs.state, float).ravel())
                if obs.action is not None:
                    parts.append(np.asarray(obs.action, float).ravel())
            out.append(np.concatenate(parts))
    return out


def test_each_trial_learns_its_databases_once_for_every_condition(tmp_path):
    experiment = load_experiment(per_trial_file(tmp_path))
    out = tmp_path / "out"
    report = run_experiment(experiment, out, {"plugin": "local", "workers": 2}, progress=False)
    assert not report.failed and len(report.ran) == 9
    learned = random_episodes(out)
    # 3 trials × (12 + 4) random episodes, not 3 conditions × that.
    assert sum(learned.values()) == 3 * (12 + 4)
    assert len(learned) == 6 and all(k.startswith("models/trial-") for k in learned)
    results = [json.loads(p.read_text()) for p in out.glob("trials/*/*/result.json")]
    for trial in range(3):
        used = {
            (r["model_sets"]["Model-1"]["database"], r["model_sets"]["Model-2"]["database"])
            for r in results
            if r["trial"] == trial
        }
        assert len(used) == 1  # every condition of the trial plans with the same databases
        assert all(f"trial-{trial}/" in d for d in used.pop())
    # Another run (one worker in this process) learns identical databases.
    again = tmp_path / "again"
    run_experiment(experiment, again, {"plugin": "local", "workers": 0}, progress=False)
    assert random_episodes(again) == learned
    for name in learned:
        assert all(
            np.array_equal(a, b)
            for a, b in zip(samples(out / name), samples(again / name), strict=True)
        )
    # Different trials have different random episodes; Model-2's are Model-1's first 4.
    first, second = sorted((out / "models").glob("trial-*/Model-1-*.sqlite"))[:2]
    assert not np.array_equal(samples(first)[0], samples(second)[0])
    small = next(first.parent.glob("Model-2-*.sqlite"))
    pairs = zip(samples(small), samples(first)[:4], strict=True)
    assert all(np.array_equal(a, b) for a, b in pairs)


def test_a_resumed_run_keeps_complete_databases_and_redoes_half_written_ones(tmp_path):
    experiment = load_experiment(per_trial_file(tmp_path))
    out = tmp_path / "out"
    run_experiment(experiment, out, {"plugin": "local", "workers": 0}, progress=False)
    kept = sorted((out / "models").glob("trial-0/*.sqlite"))
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    # Trial 1's Model-1 loses its marker (as if killed before it was written), and every
    # trial is redone: only that database is learned again (resuming its episodes).
    half = next((out / "models").glob("trial-1/Model-1-*.sqlite"))
    half.with_suffix(".json").unlink()
    for path in out.glob("trials/*/*/result.json"):
        path.unlink()
    model_items, trial_items = plan_items(experiment, out.resolve(), [], None)
    work, after = schedule(model_items, trial_items)
    relearned = [i for i, w in enumerate(work) if not hasattr(w, "condition")]
    assert [work[i].database for i in relearned] == [str(half.resolve())]
    # The trials of trial 1 wait for it and come after it; the others wait for nothing.
    for index, (item, deps) in enumerate(zip(work, after, strict=True)):
        if hasattr(item, "condition"):
            assert deps == (relearned if item.trial == 1 else []), (item.trial, deps)
            assert item.trial != 1 or index > relearned[0]
    report = run_experiment(experiment, out, {"plugin": "local", "workers": 0}, progress=False)
    assert not report.failed and len(report.ran) == 9
    assert {p: p.stat().st_mtime_ns for p in kept} == stamps
    assert half.with_suffix(".json").is_file()


def test_a_trial_never_plans_with_an_incomplete_database(tmp_path):
    from tddp.experiments.trials import run_trial

    experiment = load_experiment(per_trial_file(tmp_path))
    _, trial_items = plan_items(experiment, (tmp_path / "out").resolve(), [], None)
    with pytest.raises(Exception, match="is not complete"):
        run_trial(trial_items[0])
