"""The ``lwr`` model: Eq. 15–19, the expectation improvement, scaling, robustness, files."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pydantic
import pytest

import tddp
from tddp.core.graph import ProcessContext
from tddp.plugins.models import lwr as lwr_module
from tddp.plugins.models import lwr_search
from tddp.plugins.models.lwr import LWRModel
from tddp.testing import check_model

ROOT = Path(__file__).resolve().parents[2]


def make(**options) -> LWRModel:
    return LWRModel(LWRModel.Config(**options))


def trained(x, y, **options) -> LWRModel:
    model = make(**options)
    model.update(x, y)
    return model


def context(bounds, out_dim=1) -> ProcessContext:
    bounds = np.asarray(bounds, float)
    dim = len(bounds)
    return ProcessContext(
        name="p",
        inputs=("a",),
        output="b",
        input_names=tuple(f"x{i}" for i in range(dim)),
        output_names=tuple(f"y{i}" for i in range(out_dim)),
        input_bounds=bounds,
        output_bounds=np.full((out_dim, 2), np.nan),
        state_dim=dim,
        action_dim=0,
    )


def zero_cov(batch, dim):
    return np.zeros((batch, dim, dim))


# -- Fig. 3 -----------------------------------------------------------------------


def test_fig3_lwr_expectation_is_closer_to_sampling_than_taylor():
    spec = importlib.util.spec_from_file_location("fig3", ROOT / "docs" / "scripts" / "fig3.py")
    fig3 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fig3)
    c = fig3.curves(points=101, draws=4000)
    lwr = np.abs(c["lwr"] - c["sampling"]).mean()
    taylor = np.abs(c["taylor"] - c["sampling"]).mean()
    no_ex = np.abs(c["lwr_noex"] - c["sampling"]).mean()
    assert lwr <= 0.5 * taylor, (lwr, taylor)
    assert lwr <= 0.5 * no_ex, (lwr, no_ex)  # the improvement is what does it


# -- smooth functions -------------------------------------------------------------


def test_exact_on_linear_data():
    rng = np.random.default_rng(0)
    a = np.array([[1.0, -2.0, 0.5], [0.3, 0.0, 4.0]])
    x = rng.uniform(-1, 1, (300, 3))
    y = x @ a.T + [0.5, -1.0]
    model = trained(x, y)
    q = rng.uniform(-0.8, 0.8, (40, 3))
    cov = np.broadcast_to(0.01 * np.eye(3), (40, 3, 3))
    for c in (zero_cov(40, 3), cov):
        mean, out_cov, jac = model.predict(q, c)
        assert np.abs(mean - (q @ a.T + [0.5, -1.0])).max() < 1e-3
        assert np.abs(jac - a).max() < 1e-3 * np.abs(a).max()  # the ridge shrinks slopes
        expected = a @ c[0] @ a.T
        assert np.abs(out_cov - expected).max() < 1e-5 + 1e-3 * np.abs(expected).max()


def test_error_falls_as_samples_grow_1d_sin():
    rng = np.random.default_rng(1)
    q = np.linspace(-0.9, 0.9, 50)[:, None]
    errors = []
    for m in (20, 80, 320):
        x = rng.uniform(-1, 1, (m, 1))
        model = trained(x, np.sin(3 * x))
        errors.append(np.abs(model.predict(q, zero_cov(50, 1))[0] - np.sin(3 * q)).mean())
    assert errors[1] < 0.6 * errors[0] and errors[2] < 0.6 * errors[1], errors


def test_error_falls_as_samples_grow_5d_map():
    rng = np.random.default_rng(2)
    w = rng.standard_normal((5, 3))

    def f(x):
        return np.c_[np.sin(x @ w[:, 0]), (x @ w[:, 1]) ** 2 / 5, np.tanh(x @ w[:, 2])]

    q = rng.uniform(0.2, 0.8, (100, 5))
    errors = []
    for m in (100, 1000, 4000):
        x = rng.uniform(0, 1, (m, 5))
        model = trained(x, f(x))
        errors.append(np.abs(model.predict(q, zero_cov(100, 5))[0] - f(q)).mean())
    assert errors[1] < 0.8 * errors[0] and errors[2] < 0.8 * errors[1], errors


def test_error_covariance_matches_noise_on_noisy_linear_data():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (2000, 2))
    noise_var = 0.01
    y = x @ [1.0, -0.5] + 0.2 + np.sqrt(noise_var) * rng.standard_normal(2000)
    q = rng.uniform(-0.7, 0.7, (200, 2))
    model = trained(x, y[:, None])
    q_var = model.predict(q, zero_cov(200, 2))[1][:, 0, 0]
    assert abs(q_var.mean() / noise_var - 1.0) < 0.2, q_var.mean()
    paper = trained(x, y[:, None], error_dof="paper")
    paper_var = paper.predict(q, zero_cov(200, 2))[1][:, 0, 0]
    assert abs(q_var.mean() - noise_var) < abs(paper_var.mean() - noise_var)


def test_output_covariance_adds_propagated_input_covariance():
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (200, 2))
    y = np.c_[np.sin(2 * x[:, 0]) + x[:, 1], x[:, 0] * x[:, 1]]
    model = trained(x, y, expectation=False)
    q = rng.uniform(-0.5, 0.5, (5, 2))
    cov = np.broadcast_to([[0.02, 0.005], [0.005, 0.01]], (5, 2, 2))
    _, base, _ = model.predict(q, zero_cov(5, 2))
    _, full, jac = model.predict(q, cov)
    np.testing.assert_allclose(full, base + jac @ cov @ np.swapaxes(jac, 1, 2), atol=1e-12)


# -- kernel widths, expectation, scaling -------------------------------------------


def test_kernel_widths_from_nearest_neighbours_shrink_when_closer_points_arrive():
    model = make(scaling="none")
    model.update(np.array([[0.0], [0.1], [0.3]]), np.zeros((3, 1)))
    np.testing.assert_allclose(model.kernel_widths, [0.07, 0.07, 0.14])
    model.update([0.305], [0.0])
    np.testing.assert_allclose(model.kernel_widths, [0.07, 0.07, 0.01, 0.01])  # c_min
    lone = make(min_samples=1)
    lone.update([1.0], [2.0])
    assert lone.kernel_widths[0] == 1e6  # no neighbour: c_max


def test_expectation_option_widens_kernels_only_with_input_variance():
    rng = np.random.default_rng(5)
    x = rng.uniform(-1, 1, (50, 1))
    y = (np.abs(x) < 0.5).astype(float)
    on, off = trained(x, y), trained(x, y, expectation=False)
    q = np.array([[0.5]])
    np.testing.assert_array_equal(on.predict(q, zero_cov(1, 1))[0], off.predict(q, None)[0])
    cov = np.full((1, 1, 1), 0.02)
    assert abs(on.predict(q, cov)[0][0, 0] - off.predict(q, cov)[0][0, 0]) > 1e-3


def test_scaling_uses_bounds_then_data_range():
    rng = np.random.default_rng(6)
    x = np.c_[rng.uniform(0, 2, 30), rng.uniform(-5, 5, 30)]
    y = x[:, :1]
    bounded = LWRModel(LWRModel.Config(), context([[0.0, 4.0], [np.nan, np.nan]]))
    bounded.update(x, y)
    np.testing.assert_allclose(bounded.input_scale, [4.0, np.ptp(x[:, 1])])
    data = LWRModel(LWRModel.Config(scaling="data"), context([[0.0, 4.0], [np.nan, np.nan]]))
    data.update(x, y)
    np.testing.assert_allclose(data.input_scale, np.ptp(x, axis=0))
    raw = trained(x, y, scaling="none")
    np.testing.assert_array_equal(raw.input_scale, [1.0, 1.0])


def test_scale_floor_keeps_almost_constant_inputs_almost_constant():
    rng = np.random.default_rng(16)
    x = np.c_[rng.uniform(0, 2, 50), rng.uniform(-5, 5, 50), rng.uniform(0, 1, 50),
              10 ** rng.uniform(-13, -7, 50)]  # fmt: skip
    y = x[:, :1]
    spans = np.ptp(x, axis=0)
    model = trained(x, y)  # no bounds: the floor is 1e-4 × the median of the other spans
    expected_floor = 1e-4 * np.median(spans[:3])
    np.testing.assert_allclose(model.input_scale, [*spans[:3], expected_floor])
    # Real inputs: each one's span is far above 1e-4 of the others' median; unchanged.
    np.testing.assert_array_equal(trained(x[:, :3], y).input_scale, spans[:3])
    np.testing.assert_array_equal(trained(x, y, scale_floor=0.0).input_scale, spans)
    np.testing.assert_allclose(
        trained(x, y, scale_floor=1e-2).input_scale[3], 1e-2 * np.median(spans[:3])
    )


def test_scale_floor_is_relative_to_declared_bounds_where_given():
    rng = np.random.default_rng(17)
    x = np.c_[rng.uniform(0, 1, 40), 1e-9 * rng.uniform(size=40), 1e-9 * rng.uniform(size=40)]
    y = x[:, :1]
    bounds = [[0.0, 2.0], [-0.5, 0.5], [np.nan, np.nan]]
    data = LWRModel(LWRModel.Config(scaling="data"), context(bounds))
    data.update(x, y)
    # x1's bounds span 1: its floor is 1e-4; x2 has none: 1e-4 × the median of the other
    # dimensions' declared spans (2 and 1), not of their data ranges.
    np.testing.assert_allclose(data.input_scale, [np.ptp(x[:, 0]), 1e-4, 1.5e-4])
    bounded = LWRModel(LWRModel.Config(), context(bounds))
    bounded.update(x, y)
    np.testing.assert_allclose(bounded.input_scale, [2.0, 1.0, 1.5e-4])


def test_scale_of_constant_data_without_reference_is_one():
    x = np.ones((5, 2))
    np.testing.assert_array_equal(trained(x, x[:, :1]).input_scale, [1.0, 1.0])
    one_dim = trained(np.full((5, 1), 1e-9), np.zeros((5, 1)))
    np.testing.assert_array_equal(one_dim.input_scale, [1.0])


def test_almost_constant_inputs_do_not_blow_up_the_fit_error():
    # Four real inputs of a smooth map, three inputs at numerical-noise level
    # (1e-13…1e-7, as a never-pushed object's displacement and speed). Paired data: the
    # same samples and queries with and without the three.
    def rmse(extra, **options):
        rng, noise = np.random.default_rng(18), np.random.default_rng(19)

        def draw(n):
            x = rng.uniform(0, 1, (n, 4))
            y = np.sin(3 * x[:, :1]) + x[:, 1:2] * x[:, 2:3] - 0.5 * x[:, 3:4] ** 2
            return np.c_[x, 10 ** noise.uniform(-13, -7, (n, extra))], y

        x, y = draw(400)
        q, truth = draw(300)
        model = trained(x, y, **options)
        return float(np.sqrt(np.mean((model.predict(q, None)[0] - truth) ** 2)))

    real_only = rmse(0)
    assert rmse(3) <= 1.05 * real_only, (rmse(3), real_only)
    assert rmse(3, scale_floor=0.0) > 1.5 * real_only  # data ranges alone blow it up


def test_scaling_makes_mixed_units_learnable():
    # One input in metres (0..0.1), one in "amount" (0..1000): unscaled, the kernel ignores
    # the first; scaled per dimension both count.
    rng = np.random.default_rng(7)
    x = np.c_[rng.uniform(0, 0.1, 400), rng.uniform(0, 1000, 400)]
    f = np.sin(60 * x[:, 0]) + x[:, 1] / 1000
    q = np.c_[rng.uniform(0.01, 0.09, 100), rng.uniform(100, 900, 100)]
    truth = np.sin(60 * q[:, 0]) + q[:, 1] / 1000
    errors = {}
    for scaling in ("data", "none"):
        model = trained(x, f[:, None], scaling=scaling)
        errors[scaling] = np.abs(model.predict(q, zero_cov(100, 2))[0][:, 0] - truth).mean()
    assert errors["data"] < 0.5 * errors["none"], errors


# -- one-at-a-time equals all-at-once ------------------------------------------------


@pytest.mark.parametrize("scaling", ["bounds", "data", "none"])
def test_batch_update_equals_sequential_updates_bitwise(scaling):
    rng = np.random.default_rng(8)
    x = rng.normal(size=(80, 3)) * [1.0, 10.0, 0.1]
    x[10] = x[3]  # a duplicate
    y = np.c_[x.sum(axis=1), np.sin(x[:, 0])]
    ctx = context([[-3.0, 3.0], [np.nan, np.nan], [-1.0, 1.0]], out_dim=2)
    batch = LWRModel(LWRModel.Config(scaling=scaling), ctx)
    batch.update(x, y)
    single = LWRModel(LWRModel.Config(scaling=scaling), ctx)
    q = rng.normal(size=(7, 3))
    cov = np.broadcast_to(np.diag([0.1, 1.0, 0.001]), (7, 3, 3))
    for i in range(80):
        single.update(x[i], y[i])
        if i in (5, 40):  # predictions in between must not change the end result
            single.predict(q, cov)
    np.testing.assert_array_equal(batch.kernel_widths, single.kernel_widths)
    for a, b in zip(batch.predict(q, cov), single.predict(q, cov), strict=True):
        np.testing.assert_array_equal(a, b)


# -- large memories ----------------------------------------------------------------


@pytest.mark.parametrize("search", ["balls", "screen"])
def test_tree_search_matches_exact_weights(search, monkeypatch):
    if search == "screen":  # the one-pass bound used where balls hold many samples
        monkeypatch.setattr(lwr_search, "SCREEN_FRACTION", -1.0)
    rng = np.random.default_rng(9)
    x = rng.uniform(0, 1, (3000, 2))
    y = np.c_[np.sin(4 * x[:, 0]) * x[:, 1], x[:, 0] ** 2]
    exact = trained(x, y)
    tree = trained(x, y, tree_min_samples=100, prune_threshold=1e-12)
    q = rng.uniform(0, 1, (20, 2))
    cov = np.broadcast_to(np.diag([1e-3, 4e-3]), (20, 2, 2))
    for c in (zero_cov(20, 2), cov):
        for a, b in zip(exact.predict(q, c), tree.predict(q, c), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9)
    pruned = trained(x, y, tree_min_samples=100)  # default threshold
    np.testing.assert_allclose(pruned.predict(q, cov)[0], exact.predict(q, cov)[0], atol=1e-3)
    check_model(pruned, q)
    # Samples arriving one at a time after the trees were built.
    for i in range(40):
        x_new, y_new = x[i] * 0.5 + 0.25, y[i] * 0.5
        exact.update(x_new, y_new)
        tree.update(x_new, y_new)
        if i % 13 == 0:
            for a, b in zip(exact.predict(q, cov), tree.predict(q, cov), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9)
    assert len(tree._search.loose) >= 40  # the new samples were weighed outside the trees


def test_screening_reads_the_samples_in_tree_order_and_follows_new_samples(monkeypatch):
    monkeypatch.setattr(lwr_search, "SCREEN_FRACTION", -1.0)
    rng = np.random.default_rng(20)
    x = rng.uniform(0, 1, (600, 3))
    y = x[:, :1] ** 2
    model = trained(x, y, tree_min_samples=100)
    model.predict(x[:2], None)
    search, points = model._search, model._search_points()
    ordered = search.in_tree_order(points)
    assert search.in_tree_order(points) is ordered  # kept while the samples do not change
    order = search.tree.indices
    np.testing.assert_array_equal(np.sort(order), np.arange(600))
    np.testing.assert_array_equal(ordered.xi, points.xi[order])
    np.testing.assert_array_equal(ordered.rows, points.rows[order])
    model.update(x[:5] * 0.5, y[:5])  # loose samples come last, after the tree's
    model.predict(x[:2], None)
    now = model._search_points()
    again = model._search.in_tree_order(now)
    assert again is not ordered
    np.testing.assert_array_equal(again.xi, now.xi[np.r_[order, 600:605]])
    np.testing.assert_array_equal(again.width_sq, now.width_sq[np.r_[order, 600:605]])


# -- readiness, validation, robustness ----------------------------------------------


def test_not_ready_until_min_samples_and_predict_says_so():
    model = make()
    assert model.learned and not model.exact_jacobian and not model.ready
    model.update(np.zeros((2, 2)), np.zeros((2, 1)))
    assert not model.ready
    with pytest.raises(tddp.TddpError, match="needs 3"):
        model.predict(np.zeros((1, 2)), zero_cov(1, 2))
    model.update([1.0, 1.0], [1.0])
    assert model.ready


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_sample_is_refused_and_memory_unchanged(bad):
    model = make()
    model.update(np.eye(3), np.ones((3, 1)))
    before = model.samples
    x = np.ones((2, 3))
    x[1, 2] = bad
    with pytest.raises(tddp.TddpError, match=r"sample 1 .*non-finite input \(input\[2\]"):
        model.update(x, np.ones((2, 1)))
    with pytest.raises(tddp.TddpError, match="non-finite output"):
        model.update(np.ones((1, 3)), [[bad]])
    assert model.sample_count == 3
    for a, b in zip(before, model.samples, strict=True):
        np.testing.assert_array_equal(a, b)


def test_shape_errors_are_clear():
    model = make()
    model.update(np.zeros((3, 2)), np.zeros((3, 1)))
    with pytest.raises(tddp.TddpError, match="expected 2 inputs and 1 outputs"):
        model.update(np.zeros((1, 3)), np.zeros((1, 1)))
    with pytest.raises(tddp.TddpError, match=r"mean must be \(B, 2\)"):
        model.predict(np.zeros((1, 3)), None)
    with pytest.raises(tddp.TddpError, match="NaN or inf"):
        model.predict(np.array([[np.nan, 0.0]]), None)


def _robust_cases():
    rng = np.random.default_rng(10)
    base = rng.uniform(-1, 1, (40, 3))
    line = np.linspace(0, 1, 30)[:, None] * [1.0, 2.0, -1.0]
    yield pytest.param(
        "duplicates",
        np.repeat(base[:5], 8, axis=0),
        np.repeat(base[:5, :2], 8, axis=0),
        {},
        id="duplicates",
    )
    yield pytest.param("one sample", base[:1], base[:1, :2], {"min_samples": 1}, id="one sample")
    yield pytest.param("two samples", base[:2], base[:2, :2], {"min_samples": 1}, id="two samples")
    yield pytest.param("collinear", line, np.c_[line[:, 0], line[:, 0] ** 2], {}, id="collinear")
    yield pytest.param("constant outputs", base, np.full((40, 2), 3.5), {}, id="constant outputs")
    yield pytest.param("1e6 scale", 1e6 * base, 1e6 * base[:, :2], {}, id="1e6 scale")
    yield pytest.param(
        "1e6 scale unscaled",
        1e6 * base,
        1e6 * base[:, :2],
        {"scaling": "none"},
        id="1e6 scale unscaled",
    )
    yield pytest.param("1e6 offset", 1e6 + base, base[:, :2] + 1e6, {}, id="1e6 offset")
    yield pytest.param(
        "1e6 unscaled, trees",
        1e6 * base,
        base[:, :2],
        {"scaling": "none", "tree_min_samples": 2},
        id="1e6 unscaled, trees",
    )
    yield pytest.param("1e-6 scale", 1e-6 * base, 1e-6 * base[:, :2], {}, id="1e-6 scale")
    yield pytest.param(
        "1e-6 scale unscaled",
        1e-6 * base,
        1e-6 * base[:, :2],
        {"scaling": "none"},
        id="1e-6 scale unscaled",
    )


@pytest.mark.parametrize("name,x,y,options", list(_robust_cases()))
def test_robust_inputs_give_finite_psd_outputs(name, x, y, options):
    model = trained(x, y, **options)
    scale = np.abs(x).max()
    rng = np.random.default_rng(11)
    head = x[:3]
    queries = np.r_[head, head + 0.1 * scale * rng.standard_normal(head.shape), 10 * x[:1] + scale]
    report = check_model(model, queries)
    assert report.output_dim == 2
    if name == "constant outputs":
        np.testing.assert_allclose(model.predict(queries, None)[0], 3.5)
    if name == "duplicates":
        np.testing.assert_allclose(model.predict(x[:1], None)[0], y[:1], atol=1e-9)


# -- files and registry ------------------------------------------------------------


def test_save_load_round_trip_without_pickle(tmp_path):
    rng = np.random.default_rng(12)
    x = rng.uniform(-1, 1, (60, 2))
    ctx = context([[-1.0, 1.0], [np.nan, np.nan]], out_dim=2)
    model = LWRModel(LWRModel.Config(c_gain=0.9, expectation=False), ctx)
    model.update(x, np.c_[x[:, 0] * x[:, 1], x[:, 1]])
    path = tmp_path / "model.lwr"
    model.save(path)
    with np.load(path, allow_pickle=False) as data:  # no object arrays inside
        meta = json.loads(str(data["meta"][()]))
    assert meta["config"]["c_gain"] == 0.9 and meta["context"]["name"] == "p"
    loaded = LWRModel.load(path)
    assert loaded.config == model.config and loaded.context.output_names == ("y0", "y1")
    q = rng.uniform(-1, 1, (5, 2))
    cov = np.broadcast_to(0.01 * np.eye(2), (5, 2, 2))
    for a, b in zip(model.predict(q, cov), loaded.predict(q, cov), strict=True):
        np.testing.assert_array_equal(a, b)


def test_load_refuses_pickled_or_foreign_files(tmp_path):
    path = tmp_path / "evil.npz"
    np.savez(
        path,
        inputs=np.zeros((1, 1)),
        outputs=np.zeros((1, 1)),
        meta=np.array([{"format": "tddp-lwr"}], dtype=object),
    )
    with pytest.raises(tddp.TddpError, match="not a readable lwr model"):
        LWRModel.load(path)
    other = tmp_path / "other.npz"
    np.savez(
        other,
        inputs=np.zeros((1, 1)),
        outputs=np.zeros((1, 1)),
        meta=np.array(json.dumps({"format": "something", "version": 1})),
    )
    with pytest.raises(tddp.TddpError, match="expected a tddp-lwr file"):
        LWRModel.load(other)


def test_registered_and_configurable():
    ctx = context([[0.0, 1.0]])
    model = tddp.make("model", {"plugin": "lwr", "ridge": 1e-3, "scaling": "data"}, ctx)
    assert isinstance(model, LWRModel) and model.input_dim == 1
    with pytest.raises(pydantic.ValidationError):
        LWRModel.Config(c_gain=0.7, kernel="maxg")
    with pytest.raises(pydantic.ValidationError, match="c_min"):
        LWRModel.Config(c_min=2.0, c_max=1.0)
    with pytest.raises(pydantic.ValidationError):
        LWRModel.Config(ridge=0.0)


@pytest.mark.parametrize("options", [{}, {"error_dof": "paper"}, {"tree_min_samples": 50}])
def test_one_query_equals_its_row_of_a_batch(options):
    rng = np.random.default_rng(13)
    x = rng.uniform(-1, 1, (300, 3))
    model = trained(x, np.c_[np.sin(3 * x[:, 0]), x[:, 1] * x[:, 2]], **options)
    q = rng.uniform(-1, 1, (6, 3))
    cov = np.broadcast_to(np.diag([0.01, 0.002, 0.0]), (6, 3, 3))
    batch = model.predict(q, cov)
    for row in range(6):
        for a, b in zip(model.predict(q[row : row + 1], cov[row : row + 1]), batch, strict=True):
            np.testing.assert_allclose(a[0], b[row], rtol=1e-10, atol=1e-13)


def test_exact_weighing_in_chunks_of_queries_equals_one_pass(monkeypatch):
    rng = np.random.default_rng(14)
    x = rng.uniform(-1, 1, (300, 3))
    model = trained(x, np.c_[np.sin(3 * x[:, 0]), x[:, 1]])
    q = rng.uniform(-1, 1, (50, 3))
    cov = np.broadcast_to(np.diag([0.01, 0.002, 0.0]), (50, 3, 3))
    whole = model.predict(q, cov)
    monkeypatch.setattr(lwr_module, "DENSE_CHUNK_ELEMENTS", 7 * 300)  # 7 queries a chunk
    for a, b in zip(model.predict(q, cov), whole, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-13)
