"""``lwr`` with ``robust: bisquare``: rare gross outliers, their risk, gradients, identity."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pydantic
import pytest

from tddp.plugins.models import lwr as lwr_module
from tddp.plugins.models.lwr import LWRModel
from tddp.plugins.models.lwr_robust import R_FLOOR, refit_counts

ROOT = Path(__file__).resolve().parents[2]
ROBUST = {"robust": "bisquare"}


def trained(x, y, **options) -> LWRModel:
    model = LWRModel(LWRModel.Config(**options))
    model.update(x, y)
    return model


def smooth(x):
    return np.c_[np.sin(3 * x[:, 0]) * np.cos(2 * x[:, 1]), x[:, 0] * x[:, 1]]


def with_outliers(y, rng, rate=0.07, where=None):
    """y with 0.5–2 (random sign) added to output 0 of a ``rate`` share of the samples."""
    hit = rng.random(len(y)) < rate
    if where is not None:
        hit &= where
    dirty = y.copy()
    size = rng.uniform(0.5, 2.0, hit.sum()) * rng.choice([-1.0, 1.0], hit.sum())
    dirty[hit, 0] += size
    return dirty, hit


def zero_cov(batch, dim):
    return np.zeros((batch, dim, dim))


@pytest.mark.parametrize("seed", [0, 1])
def test_seven_percent_gross_outliers_barely_move_the_clean_point_error(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (600, 2))
    y = smooth(x) + 0.02 * rng.standard_normal((600, 2))
    dirty, hit = with_outliers(y, rng)
    q = rng.uniform(-0.9, 0.9, (400, 2))
    ratio = {}
    for name, options in (("off", {}), ("on", ROBUST)):
        clean = trained(x, y, **options).predict(q, zero_cov(400, 2))[0]
        fouled = trained(x, dirty, **options).predict(q, zero_cov(400, 2))[0]
        ratio[name] = np.abs(fouled - smooth(q)).mean() / np.abs(clean - smooth(q)).mean()
    assert ratio["on"] <= 1.25, ratio
    assert ratio["off"] >= 2.0, ratio  # what the option is for
    weights = trained(x, dirty, **ROBUST).robust_weights
    assert np.median(weights[hit]) < 0.01 and np.median(weights[~hit]) > 0.9


def test_fig3_accuracy_unchanged_within_five_percent(monkeypatch):
    spec = importlib.util.spec_from_file_location("fig3", ROOT / "docs" / "scripts" / "fig3.py")
    fig3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fig3)
    errors = {}
    config = LWRModel.Config
    for name, options in (("off", {}), ("on", ROBUST)):
        monkeypatch.setattr(
            fig3.LWRModel, "Config", lambda options=options, **k: config(**options, **k)
        )
        c = fig3.curves(points=101, draws=4000)
        errors[name] = np.abs(c["lwr"] - c["sampling"]).mean()
    assert errors["on"] <= 1.05 * errors["off"], errors


@pytest.mark.parametrize("variance", [0.0, 0.01])
def test_jacobian_agrees_with_central_differences_despite_outliers(variance):
    rng = np.random.default_rng(3)
    # Outputs of spread ~0.3, so that a push of 0.5–2 is gross (the scale floor is 0.2 std).
    a = np.array([[0.25, -0.5, 0.1], [0.1, 0.0, 0.3]])
    x = rng.uniform(-1, 1, (400, 3))
    dirty, _ = with_outliers(x @ a.T + [0.5, -1.0], rng)
    q = rng.uniform(-0.6, 0.6, (8, 3))
    cov = np.broadcast_to(variance * np.eye(3), (8, 3, 3))
    h = 1e-5
    worst = {}
    for name, options in (("off", {}), ("on", ROBUST)):
        model = trained(x, dirty, **options)
        before = model.robust_weights
        _, _, jac = model.predict(q, cov)
        numeric = np.empty_like(jac)
        for i in range(3):
            step = np.zeros(3)
            step[i] = h
            up = model.predict(q + step, cov)[0]
            down = model.predict(q - step, cov)[0]
            numeric[:, :, i] = (up - down) / (2 * h)
        worst[name] = np.abs(numeric - jac).max()
        np.testing.assert_array_equal(model.robust_weights, before)  # fixed per sample
    assert worst["on"] < 1e-3 * np.abs(a).max(), worst
    assert worst["off"] > 10 * worst["on"], worst  # the outliers bend the plain fit


def test_one_query_equals_its_row_of_a_batch_bit_for_bit():
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (500, 3))
    dirty, _ = with_outliers(np.c_[np.sin(3 * x[:, 0]), x[:, 1] * x[:, 2]], rng)
    model = trained(x, dirty, **ROBUST)
    q = rng.uniform(-1, 1, (7, 3))
    cov = np.broadcast_to(np.diag([0.01, 0.002, 0.0]), (7, 3, 3))
    batch = model.predict(q, cov)
    risk = model.outlier_risk(q, cov)
    for row in range(7):
        one = model.predict(q[row : row + 1], cov[row : row + 1])
        for a, b in zip(one, batch, strict=True):
            np.testing.assert_array_equal(a[0], b[row])
        one_risk = model.outlier_risk(q[row : row + 1], cov[row : row + 1])
        for a, b in zip(one_risk, risk, strict=True):
            np.testing.assert_array_equal(a[0], b[row])


@pytest.mark.parametrize("scaling", ["bounds", "data"])
def test_resumed_models_are_bit_identical(tmp_path, scaling):
    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, (260, 2))
    dirty, _ = with_outliers(smooth(x), rng)
    options = {**ROBUST, "scaling": scaling, "robust_start": 30}
    one_by_one = LWRModel(LWRModel.Config(**options))
    for i in range(len(x)):  # a learning run: one sample per episode, queries in between
        one_by_one.update(x[i], dirty[i])
        if i % 37 == 0 and one_by_one.ready:
            one_by_one.predict(x[:2], zero_cov(2, 2))
    at_once = trained(x, dirty, **options)  # a warm start from the database
    one_by_one.save(tmp_path / "m.npz")
    loaded = LWRModel.load(tmp_path / "m.npz")
    assert loaded.config.robust == "bisquare"
    q = rng.uniform(-1, 1, (20, 2))
    cov = np.broadcast_to(0.003 * np.eye(2), (20, 2, 2))
    reference = one_by_one.predict(q, cov)
    for other in (at_once, loaded):
        np.testing.assert_array_equal(other.robust_weights, one_by_one.robust_weights)
        for a, b in zip(other.predict(q, cov), reference, strict=True):
            np.testing.assert_array_equal(a, b)


def test_outlier_risk_is_visible_near_a_cluster_and_clean_spread_stays_bounded():
    rng = np.random.default_rng(6)
    x = rng.uniform(-1, 1, (800, 2))
    y = smooth(x) + 0.02 * rng.standard_normal((800, 2))
    near = np.hypot(x[:, 0] - 0.5, x[:, 1] - 0.5) < 0.3  # about 7 % of the samples
    dirty, hit = with_outliers(y, rng, rate=0.4, where=near)
    assert 0.02 < hit.mean() < 0.1
    clean_model, robust_model = trained(x, y), trained(x, dirty, **ROBUST)
    far = rng.uniform(-0.9, 0.9, (900, 2))
    far = far[np.hypot(far[:, 0] - 0.5, far[:, 1] - 0.5) > 0.7][:50]
    spread = {}
    for name, model in (("clean", clean_model), ("robust", robust_model)):
        spread[name] = np.sqrt(model.predict(far, zero_cov(len(far), 2))[1][:, 0, 0]).mean()
    assert spread["robust"] <= 1.25 * spread["clean"], spread  # the stated factor
    # Queries inside the cluster, with the input spread of a planned belief.
    angle, radius = rng.uniform(0, 2 * np.pi, 50), 0.15 * np.sqrt(rng.uniform(0, 1, 50))
    centre = 0.5 + np.c_[radius * np.cos(angle), radius * np.sin(angle)]
    cov = np.broadcast_to(0.005 * np.eye(2), (50, 2, 2))
    rate, risk = robust_model.outlier_risk(centre, cov)
    far_rate, _ = robust_model.outlier_risk(far, cov[: len(far)])
    assert rate.mean() > 0.15 and far_rate.mean() < 0.03, (rate.mean(), far_rate.mean())
    with_risk = robust_model.predict(centre, cov)[1]
    without = trained(x, dirty, **ROBUST, outlier_risk=False).predict(centre, cov)[1]
    np.testing.assert_allclose(with_risk - without, risk, rtol=1e-10, atol=1e-14)
    assert risk[:, 0, 0].mean() > 0.2, risk[:, 0, 0].mean()  # pushes of 0.5–2 at p > 0.15
    clean_sd = np.sqrt(clean_model.predict(centre, cov)[1][:, 0, 0]).mean()
    assert np.sqrt(with_risk[:, 0, 0]).mean() > 3 * clean_sd
    assert np.all(np.linalg.eigvalsh(with_risk) > 0)


def test_expectation_improvement_does_not_widen_onto_outliers():
    rng = np.random.default_rng(7)
    x = rng.uniform(-1, 1, (600, 2))
    y = smooth(x)
    dirty, _ = with_outliers(y, rng, rate=0.5, where=np.abs(x[:, 0] - 0.4) < 0.1)
    q = np.c_[np.full(30, 0.1), np.linspace(-0.8, 0.8, 30)]  # beside the band of outliers
    cov = np.broadcast_to(np.diag([0.02, 0.0]), (30, 2, 2))
    shift = {}
    for name, options in (("off", {}), ("on", ROBUST)):
        clean = trained(x, y, **options).predict(q, cov)[0]
        shift[name] = np.abs(trained(x, dirty, **options).predict(q, cov)[0] - clean).mean()
    assert shift["on"] < 0.25 * shift["off"], shift


def test_refit_schedule_and_few_samples():
    assert [refit_counts(20, 1.25, m) for m in (0, 19, 20, 24, 25, 31, 32)] == [
        0, 0, 20, 20, 25, 25, 32,
    ]  # fmt: skip
    model = trained(np.arange(5.0)[:, None], np.arange(5.0)[:, None] ** 2, **ROBUST)
    np.testing.assert_array_equal(model.robust_weights, np.ones(5))  # before robust_start
    assert model.outlier_risk(np.zeros((1, 1)))[0][0] == 0.0
    assert np.all(trained(*_line(60), **ROBUST).robust_weights >= R_FLOOR)


def _line(m):
    x = np.linspace(0, 1, m)[:, None]
    y = 2 * x
    y[::10] += 5.0
    return x, y


def test_robust_path_is_exact_at_large_memories(monkeypatch):
    rng = np.random.default_rng(8)
    x = rng.uniform(-1, 1, (300, 2))
    dirty, _ = with_outliers(smooth(x), rng)
    q = rng.uniform(-1, 1, (10, 2))
    small = trained(x, dirty, **ROBUST, tree_min_samples=10_000).predict(q, zero_cov(10, 2))
    large = trained(x, dirty, **ROBUST, tree_min_samples=50).predict(q, zero_cov(10, 2))
    for a, b in zip(small, large, strict=True):
        np.testing.assert_array_equal(a, b)
    assert lwr_module.LWRModel.Config(**ROBUST).outlier_risk


@pytest.mark.parametrize(
    "options",
    [{"robust": "huber"}, {**ROBUST, "robust_growth": 1.0}, {**ROBUST, "robust_tuning": 0},
     {**ROBUST, "robust_iterations": 0}, {**ROBUST, "robust_start": 1}],
)  # fmt: skip
def test_bad_robust_options_are_refused(options):
    with pytest.raises(pydantic.ValidationError):
        LWRModel.Config(**options)


def test_task_files_take_the_option_and_name_a_bad_value():
    import yaml

    import tddp

    task = yaml.safe_load((ROOT / "tests" / "data" / "learn-task.yaml").read_text())
    task["processes"][0]["model"]["robust"] = "bisquare"
    tddp.load_task(task)
    task["processes"][0]["model"]["robust"] = "huber"
    with pytest.raises(tddp.TddpError, match=r"processes\[0\]\.model\.robust"):
        tddp.load_task(task)
