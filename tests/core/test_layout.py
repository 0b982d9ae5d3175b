"""A process's input layout: states in the order of ``from``, then the acting inputs'
actions in the same order — and every path that builds inputs agrees with it."""

from __future__ import annotations

import numpy as np

import tddp
from tddp.core import layout
from tddp.core.evaluation import forward

STATES = {"b": np.array([1.0]), "c": np.array([2.0]), "a": np.array([3.0, 4.0])}
ACTIONS = {"b": np.array([5.0, 6.0]), "a": np.array([7.0])}
EXPECTED = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]


def merge_task():
    """a, b and c (c has no action) feed one process, listed as from: [b, c, a]."""

    def stage(dims, actions=None):
        block = {"state": {d: [-1.0, 1.0] for d in dims}}
        if actions:
            block["action"] = {u: [-10.0, 10.0] for u in actions}
        return block

    return tddp.load_task(
        {
            "name": "layout",
            "stages": {
                "a": stage(["a1", "a2"], ["ua"]),
                "b": stage(["b1"], ["ub1", "ub2"]),
                "c": stage(["c1"]),
                "out": {"state": {"o": None}, "reward": {"plugin": "linear", "weight": {"o": 1}}},
            },
            "processes": [
                {
                    "from": ["b", "c", "a"],
                    "to": "out",
                    "model": {"plugin": "linear", "A": [[1.0] * 4], "B": [[1.0] * 3]},
                }
            ],
            "planner": {"plugin": "random"},
        }
    )


def test_the_input_layout_is_the_same_everywhere(tmp_path):
    task = merge_task()
    (process,) = task.graph.processes
    names = ["b.b1", "c.c1", "a.a1", "a.a2", "b.ub1", "b.ub2", "a.ua"]
    assert list(process.context.input_names) == names
    assert process.state_slices == {"b": slice(0, 1), "c": slice(1, 2), "a": slice(2, 4)}
    assert process.action_slices == {"b": slice(4, 6), "a": slice(6, 7)}
    np.testing.assert_array_equal(process.assemble(STATES, ACTIONS), [EXPECTED])

    # Batches broadcast a single vector; the covariance is block-diagonal, zero for actions.
    batch = process.assemble({**STATES, "c": np.array([[2.0], [-2.0]])}, ACTIONS)
    np.testing.assert_array_equal(batch[:, 1], [2.0, -2.0])
    np.testing.assert_array_equal(batch[1, [0, 2, 3, 4, 5, 6]], [1, 3, 4, 5, 6, 7])
    covs = {s: (i + 1) * np.eye(len(v)) for i, (s, v) in enumerate(STATES.items())}
    cov = process.assemble_covariance(covs, batch=1)[0]
    np.testing.assert_array_equal(np.diag(cov), [1, 2, 3, 3, 0, 0, 0])
    assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0

    # The forward pass hands the model exactly this input.
    seen = []
    predict = process.model.predict

    def spy(mean, cov):
        seen.append(mean.copy())
        return predict(mean, cov)

    process.model.predict = spy
    belief = {s: (v, np.zeros((len(v), len(v)))) for s, v in STATES.items()}
    forward(task.graph, "b", belief, ACTIONS)
    np.testing.assert_array_equal(seen[0], [EXPECTED])

    # The database's samples of the process have the same columns.
    with tddp.Database(tmp_path / "db.sqlite", task.name, task.hash) as db:
        episode = db.begin_episode(0, seed=0)
        for name, state in STATES.items():
            db.record_observation(episode, name, state, action=ACTIONS.get(name))
        db.record_observation(episode, "out", [0.5])
        db.finish_episode(episode, total_reward=0.5)
        x, y = db.samples(list(process.inputs), "out", list(process.action_slices))
    np.testing.assert_array_equal(x, [EXPECTED])
    np.testing.assert_array_equal(y, [[0.5]])


def test_slices_skip_stages_without_actions():
    states, actions = layout.slices(["x", "y"], {"x": 2, "y": 3}, {"x": 0, "y": 1})
    assert states == {"x": slice(0, 2), "y": slice(2, 5)}
    assert actions == {"y": slice(5, 6)}
