"""tddp.testing.check_model: run over every registered model plugin, and made to fail."""

from __future__ import annotations

import numpy as np
import pytest

import tddp
from tddp.core import registry
from tddp.core.graph import ProcessContext
from tddp.testing import ModelReport, check_model

STATE_DIM, ACTION_DIM, OUT_DIM = 2, 1, 2


def example_context(name: str = "example") -> ProcessContext:
    dim = STATE_DIM + ACTION_DIM
    return ProcessContext(
        name=name,
        inputs=("a",),
        output="b",
        input_names=("x0", "x1", "u0"),
        output_names=("y0", "y1"),
        input_bounds=np.array([[-2.0, 2.0], [np.nan, np.nan], [-1.0, 1.0]])[:dim],
        output_bounds=np.full((OUT_DIM, 2), np.nan),
        state_dim=STATE_DIM,
        action_dim=ACTION_DIM,
    )


def _smooth(x, a):
    return np.c_[np.sin(x[:, 0]) + a[:, 0], x[:, 0] * x[:, 1] - 0.5 * a[:, 0]]


#: Blocks for the standard model plugins whose options cannot be guessed.
EXAMPLES = {
    "linear": {
        "plugin": "linear",
        "A": [[1.0, 0.2], [-0.3, 0.9]],
        "B": [[0.5], [0.0]],
        "c": [0.1, -0.2],
        "noise": [[0.01, 0.002], [0.002, 0.02]],
    },
    "function": {"plugin": "function", "f": _smooth, "noise": 1e-3},
    "lwr": {"plugin": "lwr"},
}


def build(entry) -> object:
    """An example model of a registered plugin, trained if it learns."""
    block = EXAMPLES.get(entry.name, {"plugin": entry.name})
    try:
        model = tddp.make("model", block, example_context(entry.name))
    except Exception as error:
        raise AssertionError(
            f"model plugin {entry.name!r} ({entry.origin}) cannot be built from {block}: "
            f"{type(error).__name__}: {error}. Add an example block for it to "
            f"EXAMPLES in {__file__}"
        ) from error
    if getattr(model, "learned", False):
        rng = np.random.default_rng(0)
        x = rng.uniform(-1, 1, (200, STATE_DIM + ACTION_DIM))
        model.update(x, _smooth(x[:, :STATE_DIM], x[:, STATE_DIM:]))
    return model


def model_entries():
    """Every model plugin that ships: tddp's own and installed entry points' (not the
    throw-away plugins other test modules register while they are collected)."""
    shipped = [
        e for e in registry.entries("model") if e.origin.startswith(("tddp.", "entry point"))
    ]
    return [pytest.param(e, id=e.name) for e in shipped]


def test_standard_models_are_registered():
    names = {e.name for e in registry.entries("model")}
    assert "lwr" in names
    missing = set(EXAMPLES) - names - {"linear", "function"}  # others are written separately
    assert not missing


def test_a_registered_model_without_an_example_fails_loudly(monkeypatch):
    class NeedsOptions(tddp.Model):
        class Config(tddp.PluginConfig):
            gain: float

    entry = registry.Entry("model", "needs-options", NeedsOptions, "a test")
    monkeypatch.setitem(registry._entries["model"], "needs-options", entry)
    with pytest.raises(AssertionError, match="Add an example block for it to EXAMPLES"):
        build(entry)


@pytest.mark.parametrize("entry", model_entries())
def test_check_model_passes_on_every_registered_model(entry):
    model = build(entry)
    inputs = np.random.default_rng(1).uniform(-0.8, 0.8, (6, STATE_DIM + ACTION_DIM))
    report = check_model(model, inputs)
    assert isinstance(report, ModelReport)
    assert report.output_dim == OUT_DIM and report.batch == 6
    assert report.jacobian_compared == bool(getattr(type(model), "exact_jacobian", False))


# -- check_model must fail on broken models -------------------------------------------


class Affine:
    """A correct model; subclasses break one thing each."""

    exact_jacobian = True
    learned = False
    ready = True
    matrix = np.array([[1.0, 2.0], [0.0, -1.0], [3.0, 0.5]])
    noise = np.diag([0.1, 0.2, 0.3])

    def predict(self, mean, cov):
        j = np.broadcast_to(self.matrix, (len(mean), 3, 2))
        return mean @ self.matrix.T, j @ cov @ np.swapaxes(j, 1, 2) + self.noise, j


class WrongJacobian(Affine):
    def predict(self, mean, cov):
        m, c, j = super().predict(mean, cov)
        return m, c, 1.1 * j


class NotPSD(Affine):
    noise = np.diag([0.1, -0.2, 0.3])


class Asymmetric(Affine):
    noise = np.array([[0.1, 0.05, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]])


class NonFinite(Affine):
    def predict(self, mean, cov):
        m, c, j = super().predict(mean, cov)
        m = m.copy()
        m[-1, 0] = np.nan
        return m, c, j


class BadShape(Affine):
    def predict(self, mean, cov):
        m, c, j = super().predict(mean, cov)
        return m, c, j[:, :, :1]


class BatchDependent(Affine):
    def predict(self, mean, cov):
        m, c, j = super().predict(mean, cov)
        return m + mean.mean(), c, j


class Unready(Affine):
    learned = True
    ready = False


class Raises(Affine):
    def predict(self, mean, cov):
        raise np.linalg.LinAlgError("Singular matrix")


INPUTS = np.array([[0.1, 0.2], [0.5, -0.3], [1.0, 1.0]])


def test_check_model_passes_a_correct_model():
    report = check_model(Affine(), INPUTS)
    assert report.jacobian_compared and report.jacobian_error < 1e-8
    assert "jacobian vs central differences" in report.checks


@pytest.mark.parametrize(
    "model, message",
    [
        (WrongJacobian(), "Jacobian differs from central differences"),
        (NotPSD(), "not positive semi-definite"),
        (Asymmetric(), "not symmetric"),
        (NonFinite(), r"non-finite mean at batch rows \[2\]"),
        (BadShape(), r"jacobian must be \(3, 3, 2\)"),
        (BatchDependent(), "differs from the batch"),
        (Unready(), "not ready"),
        (Raises(), "raised LinAlgError: Singular matrix"),
    ],
)
def test_check_model_names_what_failed(model, message):
    with pytest.raises(AssertionError, match=message):
        check_model(model, INPUTS)


def test_inexact_jacobian_is_not_compared():
    class Approximate(WrongJacobian):
        exact_jacobian = False

    report = check_model(Approximate(), INPUTS)
    assert not report.jacobian_compared and report.jacobian_error is None
