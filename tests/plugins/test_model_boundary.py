"""A model's predict return is checked where tddp receives it: a wrong shape is the model's
fault, named with its process and the expected shape, whichever planner asked."""

from __future__ import annotations

import numpy as np
import pytest

import tddp
from tddp.core.protocols import checked_prediction
from tddp.plugins.models.linear import LinearModel


@tddp.model("test-flat-mean")
class FlatMean(LinearModel):
    """A linear model that returns its one output's mean as (B,) instead of (B, 1)."""

    def predict(self, mean, cov):
        out, out_cov, jacobian = super().predict(mean, cov)
        return out[:, 0], out_cov, jacobian


def task_with(planner: dict, model: str = "test-flat-mean"):
    return tddp.load_task(
        {
            "name": "flat",
            "stages": {
                "start": {"state": {"p": [-1, 1]}, "action": {"u": [-1, 1]}},
                "end": {
                    "state": {"p": [-2, 2]},
                    "reward": {"plugin": "function", "f": lambda x: -np.square(x[:, 0])},
                },
            },
            "processes": [
                {
                    "from": ["start"],
                    "to": "end",
                    "model": {"plugin": model, "A": [[1.0]], "B": [[1.0]]},
                }
            ],
            "planner": planner,
        }
    )


@pytest.mark.parametrize(
    "planner",
    [
        {"plugin": "gd", "init_samples": 8, "max_iterations": 2},
        {"plugin": "gd", "references": False, "init_samples": 8, "max_iterations": 2},
        {"plugin": "random", "samples": 8},
        {"plugin": "ilqr", "starts": 1, "max_iterations": 2},
    ],
)
def test_a_flat_mean_is_blamed_on_the_model_with_the_expected_shape(planner):
    task = task_with(planner)
    with pytest.raises(tddp.PluginFault) as caught:
        task.plan("start", {"p": 0.1})
    fault = caught.value
    assert fault.kind == "model"
    assert fault.plugin == "test-flat-mean"
    assert fault.where == "process start->end"
    assert "predict returned a mean of shape (" in str(fault)
    assert "expected (B, D_out) = (" in str(fault)
    assert ", 1)" in str(fault)


def test_the_same_task_with_a_well_shaped_model_plans():
    task = task_with({"plugin": "gd", "init_samples": 8, "max_iterations": 2}, model="linear")
    plan = task.plan("start", {"p": 0.1})
    assert np.isfinite(plan.value)


@pytest.mark.parametrize(
    ("result", "message"),
    [
        (None, "predict returned NoneType; expected (mean, cov, jacobian)"),
        ((np.zeros((4, 2)), np.zeros((4, 2, 2))), "expected (mean, cov, jacobian)"),
        (
            (np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 2, 3))),
            "a cov of shape (4, 2); expected (B, D_out, D_out) = (4, 2, 2)",
        ),
        (
            (np.zeros((4, 2)), np.zeros((4, 2, 2)), np.zeros((4, 3, 2))),
            "a jacobian of shape (4, 3, 2); expected (B, D_out, D_in) = (4, 2, 3)",
        ),
        (("a", np.zeros((4, 2, 2)), np.zeros((4, 2, 3))), "a mean of type str"),
    ],
)
def test_checked_prediction_names_what_is_wrong(result, message):
    with pytest.raises(ValueError) as caught:
        checked_prediction(result, 4, 3, 2)
    assert message in str(caught.value)


def test_checked_prediction_passes_a_right_return_unchanged():
    mean, cov, jac = np.ones((4, 2)), np.ones((4, 2, 2)), np.ones((4, 2, 3))
    out = checked_prediction((mean, cov, jac), 4, 3, 2)
    assert all(a is b for a, b in zip(out, (mean, cov, jac), strict=True))


def test_in_a_learning_run_the_failed_episode_names_the_model(tmp_path):
    spec = {
        "name": "flat-run",
        "stages": {
            "start": {"state": {"p": [-1, 1]}, "action": {"u": [-1, 1]}},
            "end": {
                "state": {"p": [-2, 2]},
                "reward": {"plugin": "quadratic", "target": {"p": 0.0}, "weight": {"p": 1.0}},
            },
        },
        "processes": [
            {
                "from": ["start"],
                "to": "end",
                "model": {"plugin": "test-flat-mean", "A": [[1.0]], "B": [[1.0]]},
            }
        ],
        "planner": {"plugin": "gd", "init_samples": 8, "max_iterations": 2},
        "environment": {
            "plugin": "simulated",
            "truth": {"end": {"plugin": "linear", "A": [[1.0]], "B": [[1.0]]}},
        },
    }
    result = tddp.learn(
        tddp.load_task(spec), episodes=2, database=str(tmp_path / "r.sqlite"), seed=0,
        max_failures=None, progress=False,
    )  # fmt: skip
    with tddp.Database(str(tmp_path / "r.sqlite")) as db:
        rows = db.episodes()
    assert [r.status for r in rows] == ["failed", "failed"]
    assert result is not None
    for row in rows:
        assert row.reason.startswith(
            "model plugin 'test-flat-mean' at process start->end: ValueError: predict "
            "returned a mean of shape ("
        ), row.reason
        assert "expected (B, D_out) = (" in row.reason
