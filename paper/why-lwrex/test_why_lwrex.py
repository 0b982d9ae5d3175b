"""The pure functions behind paper/why-lwrex: pushes, kernel weights, outliers.

pytest imports this file with its folder first on ``sys.path`` (no ``__init__.py``
here), as Python runs a script of the folder, so the scripts import here as they import
each other when run (``python paper/why-lwrex/mechanism.py``).
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import lwrex_measures as measures
import numpy as np
import pytest

import tddp

HERE = Path(__file__).resolve().parent


def why_st5_measures():
    """paper/why-st5/measures.py, loaded from its file: it imports no neighbour, and its
    bare name ``measures`` stays free for that folder's own tests."""
    path = HERE.parent / "why-st5" / "measures.py"
    spec = importlib.util.spec_from_file_location("why_st5_measures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_pushed_is_why_st5s_definition():
    st5 = why_st5_measures()
    rng = np.random.default_rng(3)
    for _ in range(200):
        moved = rng.uniform(0, 0.03)
        angle = rng.uniform(0, 2 * math.pi)
        x2 = [
            math.atan(moved * math.cos(angle)),
            math.atan(moved * math.sin(angle)),
            0.0,
            -0.2,
            0.3,
        ]
        assert measures.displacement(x2) == pytest.approx(moved)
        assert measures.pushed(x2) == (st5.displacement(x2) > st5.PUSH_LIMIT)
    assert not measures.pushed([math.atan(0.009), 0.0, 0, 0, 0])
    assert measures.pushed([math.atan(0.011), 0.0, 0, 0, 0])
    with pytest.raises(ValueError, match="state vector"):
        measures.displacement([0.1])


def test_kernel_weights_follow_the_widened_gaussian():
    samples = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    width_sq = np.array([0.5, 0.5, 2.0])
    query = np.array([0.0, 0.0])
    off = measures.kernel_weights(query, np.zeros(2), samples, width_sq)
    assert off == pytest.approx([1.0, math.exp(-0.5 * 1 / 0.5), math.exp(-0.5 * 4 / 2.0)])
    # the expectation improvement: c_k² + σ_d² per dimension
    on = measures.kernel_weights(query, np.array([0.5, 1.0]), samples, width_sq)
    assert on == pytest.approx([1.0, math.exp(-0.5 * 1 / 1.0), math.exp(-0.5 * 4 / 3.0)])
    # widening flattens the weights: more effective samples
    assert measures.effective_samples(on) > measures.effective_samples(off)
    with pytest.raises(ValueError, match="widths > 0"):
        measures.kernel_weights(query, np.zeros(2), samples, np.zeros(3))


def test_effective_samples_share_and_widening():
    assert measures.effective_samples([1, 1, 1, 1]) == pytest.approx(4.0)
    assert measures.effective_samples([1, 0, 0]) == pytest.approx(1.0)
    assert measures.share([1.0, 3.0], [False, True]) == pytest.approx(0.75)
    # σ² = (0.2, 0) against c² = 0.1 and 0.4, weighed 3:1: 0.2 · (3/0.1 + 1/0.4) / 4
    widening = measures.widening([0.2, 0.0], [0.1, 0.4], [3.0, 1.0])
    assert widening == pytest.approx([0.2 * (30 + 2.5) / 4, 0.0])
    with pytest.raises(ValueError):
        measures.effective_samples([0.0, 0.0])


def test_quartiles_and_per_trial_means():
    q = measures.quartiles([1.0, 2.0, 3.0, 4.0, np.nan])
    assert (q["median"], q["q25"], q["q75"], q["n"]) == (2.5, 1.75, 3.25, 4)
    rows = [{"t": 1, "v": 1.0}, {"t": 0, "v": 2.0}, {"t": 1, "v": 3.0}]
    keys, means = measures.per_trial_means(rows, lambda r: r["t"], lambda r: r["v"])
    assert keys == [0, 1] and means.tolist() == [2.0, 2.0]


def test_outliers_move_the_chosen_rows_by_the_factor_times_the_sd():
    rng = np.random.default_rng(0)
    y = rng.normal(0, [1.0, 3.0], (100, 2))
    out, rows = measures.outliers(y, 0.07, 20.0, np.random.default_rng(1))
    assert rows.sum() == 7
    np.testing.assert_array_equal(out[~rows], y[~rows])
    shift = np.abs(out[rows] - y[rows]) / y.std(axis=0)
    np.testing.assert_allclose(shift, 20.0)
    same, none = measures.outliers(y, 0.0, 20.0, np.random.default_rng(1))
    assert not none.any() and np.array_equal(same, y)
    with pytest.raises(ValueError):
        measures.outliers(y, 1.5, 20.0, rng)


def test_without_pushes_drops_the_pushed_episodes_and_keeps_the_rest(tmp_path):
    import filtered

    source = tmp_path / "models.sqlite"
    moved = {0: 0.0, 1: 0.5, 2: 0.002}  # episode 1 pushed the receiver 0.5 m
    with tddp.Database(source, task_name="st5", task_hash="h") as db:
        for index, distance in moved.items():
            episode = db.begin_episode(index, 100 + index)
            db.record_observation(episode, "x1", [0.6, 0.0, 0.3], [0.4, 0.3])
            x2 = [math.atan(distance), 0.0, 0.0, -0.2, 0.3]
            db.record_observation(episode, "x2", x2, None, -(math.atan(distance) ** 2))
            db.record_plan(episode, "x1", "random", float("nan"), 0.01, 1)
            db.finish_episode(episode, "done", None, 0.1 * index)
    target = tmp_path / "clean.sqlite"
    assert filtered.without_pushes(source, target) == {"kept": [0, 2], "dropped": [1]}
    assert filtered.pushed_indices(source) == [1]
    with tddp.Database(target, readonly=True) as db, tddp.Database(source, readonly=True) as old:
        rows = db.episodes()
        assert [(r.index, r.seed, r.total_reward) for r in rows] == [(0, 100, 0.0), (2, 102, 0.2)]
        x, y = db.samples(["x1"], "x2", ["x1"])
        x_all, y_all = old.samples(["x1"], "x2", ["x1"])
        np.testing.assert_array_equal(x, x_all[[0, 2]])
        np.testing.assert_array_equal(y, y_all[[0, 2]])
        assert len(db.plans(rows[0].id)) == 1
    with pytest.raises(FileExistsError):
        filtered.without_pushes(source, target)


@pytest.mark.parametrize("variance", [0.0, 0.02])
def test_kernel_weights_are_the_lwr_models_own(variance):
    """A weighted least-squares fit with ``kernel_weights`` (the model's own widths, a
    negligible ridge) predicts what the lwr model predicts, improvement on (σ² > 0) and off."""
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 1, (40, 2))
    y = np.stack([np.sin(3 * x[:, 0]) + x[:, 1] ** 2, np.cos(2 * x[:, 1])], axis=1)
    model = tddp.make("model", {"plugin": "lwr", "ridge": 1e-12, "scaling": "none"})
    model.update(x, y)
    query = np.array([0.4, 0.7])
    cov = variance * np.eye(2)
    mean, _, _ = model.predict(query[None], cov[None])
    w = measures.kernel_weights(query, np.diag(cov), x, model.kernel_widths**2)
    features = np.hstack([x, np.ones((len(x), 1))])
    beta = np.linalg.solve(features.T @ (w[:, None] * features), features.T @ (w[:, None] * y))
    np.testing.assert_allclose(mean[0], np.append(query, 1.0) @ beta, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("condition", ["Grad/Full", "Grad/NoLWRex"])
@pytest.mark.parametrize("variant", ["clean", "outliers"])
def test_the_chain_copy_replans_the_recorded_seed(condition, variant):
    """chain.py and chain.yaml are the chain chain-outliers.json was made with: seed 0's
    plan on 30 episodes gives the recorded true and predicted J."""
    import chain_outliers

    recorded = json.loads((HERE / "chain-outliers.json").read_text(encoding="utf-8"))
    run = recorded["results"]["30"]["runs"][f"{condition} {variant}"]
    share = recorded["fraction"] if variant == "outliers" else 0.0
    expectation = condition == "Grad/Full"
    task, database, _ = chain_outliers.learned(30, expectation, 1, share, recorded["factor"])
    result = task.plan(
        "x0",
        chain_outliers.chain.START,
        database=database,
        seed=0,
        planner=task.planner({"plugin": "gd"}),
    )
    true_j = float(chain_outliers.chain.true_j(chain_outliers.chain.START, result.vector)[0])
    assert true_j == pytest.approx(run["true_j"][0], rel=1e-9, abs=1e-12)
    assert float(result.value) == pytest.approx(run["predicted_j"][0], rel=1e-9, abs=1e-12)
