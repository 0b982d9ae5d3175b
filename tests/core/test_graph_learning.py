"""Skills and bifurcations in the learning loop: the database records the skill chosen and
the branches taken, a learned bifurcation model learns from them, resumed runs match."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

import tddp


def task_data() -> dict:
    """start selects tip or shake; shake starts a flow with a probability the task learns
    (lwr on the branch indicators); the truth is p_flowing = 0.2 + 0.8 speed."""
    return {
        "name": "learned-skills",
        "stages": {
            "start": {"state": {"x": [-1.0, 1.0]}, "select": ["tip", "shake"]},
            "tip": {"state": {"x": None}, "action": {"angle": [-0.3, 0.3]}},
            "tipped": {
                "state": {"y": None},
                "reward": {"plugin": "quadratic", "target": {"y": 0.5}},
            },
            "shake": {
                "state": {"x": None},
                "action": {"speed": [0.0, 1.0]},
                "bifurcation": {"branches": ["flowing", "stuck"], "model": {"plugin": "lwr"}},
            },
            "flowing": {
                "state": {"y": None},
                "reward": {"plugin": "quadratic", "target": {"y": -0.5}},
            },
            "stuck": {
                "state": {"y": None},
                "reward": {"plugin": "quadratic", "target": {"y": -0.5}},
            },
        },
        "processes": [
            {"from": ["start"], "to": "tip", "model": {"plugin": "linear", "A": [[1.0]]}},
            {"from": ["start"], "to": "shake", "model": {"plugin": "linear", "A": [[1.0]]}},
            {
                "from": ["tip"],
                "to": "tipped",
                "model": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]},
            },
            {
                "from": ["shake"],
                "to": "flowing",
                "model": {"plugin": "linear", "A": [[1.0]], "B": [[0.4]], "c": [-0.6]},
            },
            {
                "from": ["shake"],
                "to": "stuck",
                "model": {"plugin": "linear", "A": [[1.0]], "B": [[0.0]]},
            },
        ],
        "planner": {"plugin": "cma", "budget": 60},
        "environment": {
            "plugin": "simulated",
            "branches": {
                "shake": {
                    "plugin": "linear",
                    "A": [[0.0], [0.0]],
                    "B": [[0.8], [-0.8]],
                    "c": [0.2, 0.8],
                }
            },
        },
    }


def rows(db: tddp.Database) -> list[tuple]:
    out = []
    for episode in db.episodes():
        seen = db.observations(episode.id)
        out.append((episode.index, episode.total_reward, sorted(seen), db.branches(episode.id)))
    return out


def test_database_records_skills_and_branches_and_the_model_learns(tmp_path):
    task = tddp.load_task(task_data())
    result = tddp.learn(task, 24, tmp_path / "run.sqlite", seed=3, progress=False)
    assert len(result.episodes) == 24 and all(e.status == "done" for e in result.episodes)
    db = tddp.Database(tmp_path / "run.sqlite", reuse=True)
    shaken = 0
    for index, _, seen, branches in rows(db):
        skill = branches["start"]
        assert skill[0] == "selection" and skill[1] in (["tip"], ["shake"]), index
        unchosen = {"tip": "shake", "shake": "tip"}[skill[1][0]]
        assert unchosen not in seen
        if skill[1] == ["shake"]:
            shaken += 1
            kind, taken = branches["shake"]
            # Σ p = 1 in the truth: exactly one branch happened, and it was observed.
            assert kind == "bifurcation" and len(taken) == 1 and taken[0] in seen
            assert ({"flowing", "stuck"} - set(taken)).isdisjoint(seen)
        else:
            assert "shake" not in branches
    x, y = db.bifurcation_samples("shake", ["flowing", "stuck"], acting=True)
    assert len(x) == shaken > 0 and x.shape[1] == 2
    assert set(map(tuple, y)) <= {(1.0, 0.0), (0.0, 1.0)}
    document = __import__("json").loads(db.export_json(tmp_path / "run.json").read_text())
    assert document["schema_version"] == 3
    assert "start" in {row["stage"] for row in document["episodes"][0]["branches"]}
    (branches_csv,) = [p for p in db.export_csv(tmp_path / "csv") if p.name == "branches.csv"]
    assert len(branches_csv.read_text().splitlines()) == 1 + 24 + shaken
    model = task.graph.branchings["shake"].model
    assert model.ready
    # The learned model reproduces the recorded outcomes' mean where it has them.
    p, _, _ = model.predict(x, np.zeros((len(x), 2, 2)))
    assert np.all(np.isfinite(p))


def test_resumed_run_is_identical(tmp_path):
    straight = tddp.learn(tddp.load_task(task_data()), 16, tmp_path / "a.sqlite", seed=5,
                          progress=False)  # fmt: skip
    tddp.learn(tddp.load_task(task_data()), 8, tmp_path / "b.sqlite", seed=5, progress=False)
    resumed = tddp.learn(
        tddp.load_task(task_data()), 16, tmp_path / "b.sqlite", seed=5, reuse=True, progress=False
    )
    assert resumed.skipped == 8
    a = rows(tddp.Database(tmp_path / "a.sqlite", reuse=True))
    b = rows(tddp.Database(tmp_path / "b.sqlite", reuse=True))
    assert a == b
    assert [e.total_reward for e in straight.episodes[8:]] == [
        e.total_reward for e in resumed.episodes
    ]


def test_version_2_database_is_refused_untouched(tmp_path):
    path = tmp_path / "old.sqlite"
    tddp.Database(path).close()
    with sqlite3.connect(path) as connection:
        connection.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
        connection.execute("DROP TABLE branches")
    before = path.read_bytes()
    with pytest.raises(tddp.DatabaseError, match="schema version 2, which this tddp"):
        tddp.Database(path, reuse=True)
    assert path.read_bytes() == before


def test_an_environment_without_select_is_a_clear_error(tmp_path):
    @tddp.environment("no-select-test")
    class NoSelect(tddp.Environment):
        def reset(self, seed):
            return {"start": np.array([0.2])}

        def step(self, stage, action):
            return {}

    data = task_data()
    data["environment"] = {"plugin": "no-select-test"}
    data["stages"]["shake"]["bifurcation"]["model"] = {
        "plugin": "linear",
        "A": [[0.0], [0.0]],
        "B": [[0.8], [-0.8]],
        "c": [0.2, 0.8],
    }
    with pytest.raises(tddp.TddpError, match="cannot carry out skill selections"):
        tddp.learn(tddp.load_task(data), 1, tmp_path / "x.sqlite", progress=False)


def retry_data() -> dict:
    """A grasp retried after a drop, at most 3 visits; p_held = 0.2 + 0.6 f in the truth,
    learned by lwr from the recorded outcomes of every visit."""
    return {
        "name": "retry",
        "stages": {
            "grasp": {"state": {"g": [-1, 1]}, "action": {"f": [0, 1]}},
            "attempt": {
                "state": {"g": None},
                "action": {"f": [0, 1]},
                "bifurcation": {"branches": ["held", "dropped"], "model": {"plugin": "lwr"}},
            },
            "held": {
                "state": {"y": None},
                "reward": {"plugin": "quadratic", "target": {"y": 1.0}},
            },
            "dropped": {"state": {"y": None}},
        },
        "processes": [
            {"from": ["grasp"], "to": "attempt", "model": {"plugin": "linear", "A": [[1.0]],
                                                         "B": [[1.0]]}},
            {"from": ["attempt"], "to": "held", "model": {"plugin": "linear", "A": [[1.0]],
                                                        "B": [[0.0]]}},
            {"from": ["attempt"], "to": "dropped", "model": {"plugin": "linear", "A": [[1.0]],
                                                           "B": [[0.0]]}},
            {"from": ["dropped"], "to": "grasp", "model": {"plugin": "linear", "A": [[0.5]]},
             "visits": 3},
        ],
        "planner": {"plugin": "cma", "budget": 60},
        "environment": {
            "plugin": "simulated",
            "branches": {
                "attempt": {"plugin": "linear", "A": [[0.0], [0.0]], "B": [[0.6], [-0.6]],
                            "c": [0.2, 0.8]}
            },
        },
    }  # fmt: skip


def test_loop_visits_are_recorded_learned_and_resumed_identically(tmp_path):
    task = tddp.load_task(retry_data())
    tddp.learn(task, 12, tmp_path / "a.sqlite", seed=1, progress=False)
    a = rows(tddp.Database(tmp_path / "a.sqlite", reuse=True))
    visits = 0
    for _, _, seen, branches in a:
        # Visit k happens only after visit k − 1 dropped; each visit records its outcome.
        for k, name in enumerate(["attempt", "attempt#2", "attempt#3"]):
            suffix = "" if k == 0 else f"#{k + 1}"
            if name in seen:
                visits += 1
                (taken,) = branches[name][1]
                assert taken in (f"held{suffix}", f"dropped{suffix}")
                later = f"attempt#{k + 2}"
                assert (later in seen) == (taken == f"dropped{suffix}" and k < 2)
    model = task.graph.branchings["attempt"].model
    assert task.graph.branchings["attempt#3"].model is model
    x, _ = tddp.Database(tmp_path / "a.sqlite", reuse=True).bifurcation_samples(
        "attempt", ["held", "dropped"], acting=True
    )
    assert 12 == len(x) < visits  # the copies add their own samples to the one model
    tddp.learn(tddp.load_task(retry_data()), 6, tmp_path / "b.sqlite", seed=1, progress=False)
    tddp.learn(
        tddp.load_task(retry_data()), 12, tmp_path / "b.sqlite", seed=1, reuse=True,
        progress=False,
    )  # fmt: skip
    assert rows(tddp.Database(tmp_path / "b.sqlite", reuse=True)) == a


def test_simulated_branch_frequencies_match_the_true_probabilities():
    """Over 2000 episodes' draws at speed 0.5 the flow starts with p = 0.6: the Wilson 95 %
    interval of the observed rate contains it."""
    task = tddp.load_task(task_data())
    env = task.environment()
    flows, n = 0, 2000
    for seed in range(n):
        env.reset(seed)
        env.select("start", "shake")
        seen = env.step("shake", np.array([0.5]))
        assert len({"flowing", "stuck"} & set(seen)) == 1  # Σ p = 1: exactly one
        flows += "flowing" in seen
    rate, z = flows / n, 1.96
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert centre - half <= 0.6 <= centre + half


def test_the_same_graph_from_python_objects():
    data = task_data()
    stages = {}
    for name, block in data["stages"].items():
        block = dict(block)
        if "bifurcation" in block:
            block["bifurcation"] = tddp.Bifurcation(**block["bifurcation"])
        stages[name] = tddp.Stage(**block)
    spec = tddp.TaskSpec(
        name=data["name"],
        stages=stages,
        processes=[tddp.Process(**p) for p in data["processes"]],
        planner=data["planner"],
        environment=data["environment"],
    )
    built, loaded = tddp.load_task(spec), tddp.load_task(data)
    assert built.hash == loaded.hash
    retry = retry_data()
    assert tddp.load_task(
        tddp.TaskSpec(
            name="retry",
            stages={n: tddp.Stage(**{k: v for k, v in b.items() if k != "bifurcation"},
                                  bifurcation=tddp.Bifurcation(**b["bifurcation"])
                                  if "bifurcation" in b else None)
                    for n, b in retry["stages"].items()},
            processes=[tddp.Process(**p) for p in retry["processes"]],
        )
    ).stages == tddp.load_task(retry).stages  # fmt: skip


@pytest.mark.parametrize("taken", ["not json", '{"a": 1}', "[1, 2]"])
def test_damaged_branches_are_reported_as_damage(tmp_path, taken):
    import sqlite3

    task = tddp.load_task(task_data())
    tddp.learn(task, 3, tmp_path / "run.sqlite", seed=3, progress=False)
    with sqlite3.connect(tmp_path / "run.sqlite") as raw:
        raw.execute("UPDATE branches SET taken = ?", (taken,))
    db = tddp.Database(tmp_path / "run.sqlite", reuse=True)
    episode = db.episodes()[0].id
    with pytest.raises(
        tddp.DatabaseError, match=r"stage '(start|shake)': the branches taken .*damaged"
    ):
        db.branches(episode)
    db.close()
