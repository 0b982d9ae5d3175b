"""The ``nn`` model: the protocol, Monte Carlo covariance, on-line determinism, files."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import yaml

import tddp
from tddp.core.errors import TddpError
from tddp.core.graph import ProcessContext
from tddp.plugins.models import nn as nn_module
from tddp.plugins.models import nn_networks
from tddp.plugins.models.nn import NNModel
from tddp.testing import check_model

# One small network shape for the whole module keeps JAX's compilations few.
SMALL = {"hidden": (16, 16), "steps_per_round": 20, "batch_size": 16}
D_IN, D_OUT = 3, 2


def make(**options) -> NNModel:
    return NNModel(NNModel.Config(**{**SMALL, **options}))


def truth(x: np.ndarray) -> np.ndarray:
    return np.c_[np.sin(2.0 * x[:, 0]) + x[:, 2], x[:, 0] * x[:, 1]]


def data(count: int, seed: int = 0, noise: float = 0.05):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (count, D_IN))
    return x, truth(x) + noise * rng.standard_normal((count, D_OUT))


def trained(count: int = 60, **options) -> NNModel:
    model = make(**options)
    model.update(*data(count))
    return model


def same(a, b) -> bool:
    return all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))


QUERIES = np.random.default_rng(9).uniform(-0.8, 0.8, (5, D_IN))


# -- the protocol ------------------------------------------------------------------


@pytest.mark.parametrize("members", [1, 3])
def test_check_model_passes_with_exact_jacobians(members):
    report = check_model(trained(ensemble=members), QUERIES)
    assert report.jacobian_compared and report.jacobian_error < 1e-6
    assert report.output_dim == D_OUT


def test_not_ready_before_min_samples_and_a_clear_error():
    model = make(min_samples=5)
    model.update(*data(4))
    assert not model.ready and model.rounds == 0
    with pytest.raises(TddpError, match="trains first at 5"):
        model.predict(QUERIES)
    model.update(*data(1, seed=1))
    assert model.ready and model.rounds == 1


def test_bad_queries_are_refused_with_shapes_named():
    model = trained()
    with pytest.raises(TddpError, match=r"mean must be \(B, 3\)"):
        model.predict(np.zeros((2, 4)))
    with pytest.raises(TddpError, match=r"cov must be \(2, 3, 3\)"):
        model.predict(np.zeros((2, 3)), np.zeros((2, 2, 2)))
    with pytest.raises(TddpError, match="NaN or inf"):
        model.predict(np.full((1, 3), np.nan))


def test_plugin_is_registered_and_built_from_a_block():
    built = tddp.make("model", {"plugin": "nn", "ensemble": 2, "hidden": [8]})
    assert isinstance(built, NNModel) and built.config.ensemble == 2
    with pytest.raises(Exception, match="hidden width must be in"):
        NNModel.Config(hidden=(8, 0))


def test_missing_extra_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "tddp.plugins.models.nn_networks", None)
    with pytest.raises(TddpError, match=r"pip install 'tddp\[nn\]'"):
        NNModel()


# -- the covariance against Monte Carlo --------------------------------------------


def test_covariance_is_the_mixture_covariance_by_monte_carlo():
    """Draw x ~ N(x̄, Σ), a member uniformly, then y ~ N(μ_e(x), diag var_e(x)): with a
    small Σ the sample covariance of y must match model error + spread + J Σ Jᵀ."""
    model = trained(ensemble=3)
    x_bar = np.array([0.2, -0.3, 0.1])
    root = np.array([[0.05, 0.0, 0.0], [0.02, 0.04, 0.0], [0.0, 0.01, 0.03]])
    sigma = root @ root.T
    mean, cov, _ = model.predict(x_bar, sigma[None])
    rng = np.random.default_rng(4)
    draws = 40000
    x = x_bar + rng.standard_normal((draws, D_IN)) @ root.T
    xi = (x - model._scaling[0]) / model._scaling[1]
    c_out, s_out = model._scaling[2], model._scaling[3]
    with nn_module._x64():
        f, g, _ = model._net.predictor("silu")(model._params, xi)
    members = rng.integers(0, 3, draws)
    rows = np.arange(draws)
    mu = c_out + s_out * np.asarray(f)[members, rows]
    std = s_out * np.exp(0.5 * np.asarray(g)[members, rows])
    y = mu + std * rng.standard_normal((draws, D_OUT))
    sample_cov = np.cov(y.T)
    # Standard error of a covariance entry ≈ sqrt((σ_ii σ_jj + σ_ij²) / n); allow 5 of them
    # plus the linearisation's own error.
    diag = np.diag(cov[0])
    tolerance = 5 * np.sqrt((np.outer(diag, diag) + cov[0] ** 2) / draws) + 0.03 * diag.max()
    assert np.all(np.abs(sample_cov - cov[0]) < tolerance), (sample_cov, cov[0])
    assert np.allclose(y.mean(axis=0), mean[0], atol=5 * np.sqrt(diag / draws) + 0.01)


def test_ensemble_spread_is_added_and_one_member_has_none():
    one, three = trained(ensemble=1), trained(ensemble=3)
    far = np.array([[3.0, 3.0, -3.0]])  # outside the data: the members disagree
    _, cov_one, _ = one.predict(far)
    _, cov_three, _ = three.predict(far)
    c_in, s_in, c_out, s_out = three._scaling
    with nn_module._x64():
        f, g, _ = three._net.predictor("silu")(three._params, (far - c_in) / s_in)
    means = c_out + s_out * np.asarray(f)[:, 0]
    spread = np.cov(means.T, bias=True)
    error = np.diag((np.square(s_out) * np.exp(np.asarray(g)[:, 0])).mean(axis=0))
    assert np.allclose(cov_three[0], spread + error, rtol=1e-10, atol=1e-14)
    assert np.trace(spread) > 0
    assert np.all(np.linalg.eigvalsh(cov_one[0]) > 0)


# -- learning ----------------------------------------------------------------------


def test_learns_a_smooth_function_far_better_than_its_mean():
    model = trained(count=300, steps_per_round=40)
    x, _ = data(200, seed=5)
    mean, cov, _ = model.predict(x)
    error = np.abs(mean - truth(x)).mean()
    baseline = np.abs(truth(x) - truth(x).mean(axis=0)).mean()
    assert error < 0.3 * baseline, (error, baseline)
    assert np.all(np.isfinite(cov))


def test_predicted_variance_follows_the_noise_level():
    """Heteroscedastic data: noise 0.02 where x0 < 0, 0.2 where x0 > 0."""
    rng = np.random.default_rng(2)
    x = rng.uniform(-1.0, 1.0, (400, D_IN))
    noise = np.where(x[:, :1] < 0, 0.02, 0.2)
    y = truth(x) + noise * rng.standard_normal((400, D_OUT))
    model = make(variance_loss="nll", train_every=20, steps_per_round=400)
    model.update(x, y)
    low = model.predict(np.array([[-0.6, 0.0, 0.0]]))[1][0]
    high = model.predict(np.array([[0.6, 0.0, 0.0]]))[1][0]
    assert np.all(np.diag(high) > 4 * np.diag(low)), (np.diag(low), np.diag(high))


# -- on-line determinism -----------------------------------------------------------


def test_updates_at_once_in_parts_or_one_by_one_give_the_same_model_bit_for_bit():
    x, y = data(40)
    whole = make(train_every=3)
    whole.update(x, y)
    parts = make(train_every=3)
    for cut in np.split(np.arange(40), [1, 7, 8, 25]):
        parts.update(x[cut], y[cut])
    single = make(train_every=3)
    for i in range(40):
        single.update(x[i], y[i])
    assert whole.rounds == parts.rounds == single.rounds == len(range(3, 41, 3))
    reference = whole.predict(QUERIES, None)
    assert same(parts.predict(QUERIES, None), reference)
    assert same(single.predict(QUERIES, None), reference)


def test_the_seed_decides_the_model():
    assert same(trained(seed=4).predict(QUERIES), trained(seed=4).predict(QUERIES))
    assert not np.allclose(trained(seed=4).predict(QUERIES)[0], trained(seed=5).predict(QUERIES)[0])


def test_a_resumed_learning_run_equals_an_uninterrupted_one(tmp_path):
    spec = yaml.safe_load(LEARN_TASK)
    tddp.learn(tddp.load_task(spec), 8, tmp_path / "whole.sqlite", seed=3, progress=False)
    for episodes in (3, 8):  # a new task object each time, as a fresh process would build
        tddp.learn(
            tddp.load_task(spec), episodes, tmp_path / "parts.sqlite", seed=3, progress=False
        )

    def rewards(path):
        with tddp.Database(path, readonly=True) as db:
            return [e.total_reward for e in db.episodes()]

    assert rewards(tmp_path / "parts.sqlite") == rewards(tmp_path / "whole.sqlite")
    assert len(rewards(tmp_path / "whole.sqlite")) == 8


LEARN_TASK = """
name: learn-nn
stages:
  start:
    state: {p: [-1.0, 1.0]}
    action: {u: [-1.0, 1.0]}
  middle:
    state: {q: null}
  end:
    state: {r: null}
    reward: {plugin: quadratic, target: {r: 0.5}, weight: {r: 1.0}}
processes:
  - {from: [start], to: middle, model: {plugin: nn, hidden: [16, 16], steps_per_round: 20,
     batch_size: 16}}
  - {from: [middle], to: end, model: {plugin: nn, hidden: [16, 16], steps_per_round: 20,
     batch_size: 16}}
evaluation: {kind: sum}
planner: {plugin: random, samples: 64}
environment:
  plugin: simulated
  truth:
    middle: {plugin: linear, A: [[0.6]], B: [[0.8]], noise: 1.0e-4}
    end: {plugin: linear, A: [[1.5]], c: [-0.2], noise: 1.0e-4}
"""


# -- bad samples and diverging training --------------------------------------------


def test_non_finite_samples_are_refused_and_the_model_is_unchanged():
    model = trained()
    before = model.predict(QUERIES)
    x, y = data(3, seed=7)
    y[1, 0] = np.inf
    with pytest.raises(TddpError, match=r"sample 1 of this update has a non-finite output"):
        model.update(x, y)
    assert model.sample_count == 60 and model.rounds == 58
    assert same(model.predict(QUERIES), before)


def test_a_diverging_round_is_refused_and_the_model_is_unchanged(monkeypatch):
    model = trained()
    before, rounds = model.predict(QUERIES), model.rounds
    monkeypatch.setattr(nn_networks, "all_finite", lambda tree: False)
    with pytest.raises(TddpError, match="diverged"):
        model.update(*data(5, seed=8))
    assert model.sample_count == 60 and model.rounds == rounds
    assert same(model.predict(QUERIES), before)


# -- scaling -----------------------------------------------------------------------


def context(input_bounds, output_bounds) -> ProcessContext:
    return ProcessContext(
        name="p",
        inputs=("a",),
        output="b",
        input_names=tuple(f"x{i}" for i in range(len(input_bounds))),
        output_names=tuple(f"y{i}" for i in range(len(output_bounds))),
        input_bounds=np.asarray(input_bounds, float),
        output_bounds=np.asarray(output_bounds, float),
        state_dim=len(input_bounds),
        action_dim=0,
    )


def test_bounds_scale_where_given_and_the_data_range_elsewhere():
    ctx = context([[0.0, 4.0], [np.nan, np.nan], [-1.0, 1.0]], [[np.nan, np.nan], [-2, 2]])
    model = NNModel(NNModel.Config(**SMALL), ctx)
    x, y = data(30)
    model.update(x, y)
    c_in, s_in, c_out, s_out = model._scaling
    assert np.allclose(c_in[[0, 2]], [2.0, 0.0]) and np.allclose(s_in[[0, 2]], [2.0, 1.0])
    assert np.isclose(s_in[1], 0.5 * np.ptp(x[:, 1])) and np.isclose(s_out[1], 2.0)
    assert np.isclose(c_out[0], 0.5 * (y[:, 0].min() + y[:, 0].max()))


def test_rescaled_weights_compute_the_same_prediction_in_raw_units():
    rng = np.random.default_rng(3)
    params = nn_networks.init_params(rng, 2, D_IN, D_OUT, (16, 16))
    old = (rng.normal(size=3), rng.uniform(0.5, 2, 3), rng.normal(size=2), rng.uniform(0.5, 2, 2))
    new = (rng.normal(size=3), rng.uniform(0.5, 2, 3), rng.normal(size=2), rng.uniform(0.5, 2, 2))
    x = rng.uniform(-1, 1, (4, D_IN))
    moved = nn_networks.rescaled(params, old, new)
    results = []
    with nn_module._x64():
        for p, (c_in, s_in, c_out, s_out) in ((params, old), (moved, new)):
            f, g, jf = nn_networks.predictor("silu")(p, (x - c_in) / s_in)
            results.append(
                (
                    c_out + s_out * np.asarray(f),
                    np.square(s_out) * np.exp(np.asarray(g)),
                    np.asarray(jf) * (s_out[:, None] / s_in),
                )  # fmt: skip
            )
    (mean_a, var_a, jac_a), (mean_b, var_b, jac_b) = results
    assert np.allclose(mean_a, mean_b, rtol=1e-9, atol=1e-12)
    assert np.allclose(jac_a, jac_b, rtol=1e-9, atol=1e-12)
    # The log-variance's soft upper bound makes its shift exact only far below the bound.
    assert np.allclose(var_a, var_b, rtol=1e-2)


def test_data_scaling_moves_without_changing_predictions_between_rounds():
    model = make(scaling="data", train_every=1000)  # rounds at 3, 1003, ...
    x, y = data(3)
    model.update(x, y)
    before = model.predict(QUERIES)
    wide_x, wide_y = 3 * data(1, seed=11)[0], 3 * data(1, seed=11)[1]
    model._ranges.extend(np.r_[x, wide_x], np.r_[y, wide_y], 4)  # the next round's scaling
    from tddp.plugins.models.nn_scaling import scaling

    new = scaling(model._ranges, model._bounds, "data")
    old = model._scaling
    model._params = nn_networks.rescaled(model._params, old, new)
    model._scaling = new
    after = model.predict(QUERIES)
    assert not np.allclose(new[1], old[1]) and not np.allclose(new[3], old[3])
    assert np.allclose(after[0], before[0], rtol=1e-9, atol=1e-12)
    assert np.allclose(after[2], before[2], rtol=1e-8, atol=1e-12)


# -- files -------------------------------------------------------------------------


def test_save_load_predicts_and_continues_identically(tmp_path):
    ctx = context([[-1, 1]] * 3, [[np.nan, np.nan]] * 2)
    model = NNModel(NNModel.Config(**SMALL, ensemble=2), ctx)
    model.update(*data(20))
    model.save(tmp_path / "m.npz")
    loaded = NNModel.load(tmp_path / "m.npz")
    assert loaded.context.name == "p"
    assert np.array_equal(loaded.context.input_bounds, ctx.input_bounds)
    assert same(loaded.predict(QUERIES), model.predict(QUERIES))
    more = data(7, seed=3)
    model.update(*more)
    loaded.update(*more)
    assert loaded.rounds == model.rounds
    assert same(loaded.predict(QUERIES), model.predict(QUERIES))


def test_an_untrained_model_round_trips(tmp_path):
    model = make(min_samples=10)
    model.update(*data(4))
    model.save(tmp_path / "m.npz")
    loaded = NNModel.load(tmp_path / "m.npz")
    assert loaded.sample_count == 4 and not loaded.ready
    loaded.update(*data(6, seed=1))
    model.update(*data(6, seed=1))
    assert same(loaded.predict(QUERIES), model.predict(QUERIES))


def test_files_with_pickles_or_of_another_kind_are_refused(tmp_path):
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, meta=np.array([{"format": "tddp-nn"}], dtype=object))
    with pytest.raises(TddpError, match="not a readable nn model file"):
        NNModel.load(pickled)
    trained(count=10).save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as stored:
        arrays = {k: stored[k] for k in stored.files}
    arrays["param_0"] = arrays["param_0"][:, :1]
    np.savez(tmp_path / "damaged.npz", **arrays)
    with pytest.raises(TddpError, match="malformed nn model file"):
        NNModel.load(tmp_path / "damaged.npz")
    import json

    np.savez(tmp_path / "list.npz", meta=np.array(json.dumps([1, 2])))
    with pytest.raises(TddpError, match="its meta is not an object"):
        NNModel.load(tmp_path / "list.npz")
    huge = {"format": "tddp-nn", "version": 1, "config": {"hidden": [10**9]}}
    np.savez(tmp_path / "huge.npz", meta=np.array(json.dumps(huge)))
    with pytest.raises(TddpError, match="malformed nn model file.*hidden width"):
        NNModel.load(tmp_path / "huge.npz")
    from tddp.plugins.models.lwr import LWRModel

    lwr = LWRModel()
    lwr.update(*data(5))
    lwr.save(tmp_path / "lwr.npz")
    with pytest.raises(TddpError, match="expected a tddp-nn file"):
        NNModel.load(tmp_path / "lwr.npz")


# -- the pouring experiment files --------------------------------------------------


@pytest.mark.parametrize("name", ["fig8-nn.yaml", "fig8-nn-long.yaml"])
def test_the_pouring_experiment_files_compare_lwr_and_nn(name):
    pytest.importorskip("tddp_pouring")
    from pathlib import Path

    from tddp.experiments import load_experiment

    root = Path(__file__).resolve().parents[2]
    experiment = load_experiment(root / "tasks" / "pouring" / "experiments" / name)
    plugins = {
        c.name: [p["model"]["plugin"] for p in c.task["processes"]] for c in experiment.conditions
    }
    assert plugins == {"LWR": ["lwr"] * 4, "NN": ["nn"] * 4, "NN/E5": ["nn"] * 4}
    ensembles = [
        p["model"].get("ensemble") for p in experiment.condition("NN/E5").task["processes"]
    ]
    assert ensembles == [5] * 4
    assert experiment.spec.trials == 10
