"""Action bounds: rounding past a bound is the bound, and every bundled task's action
bounds lie inside the plugin's (so a plan at a task's bound is never refused)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tddp
import yaml

from tddp_pouring import stages
from tddp_pouring.environment import ALL_ACTION_BOUNDS, ALL_ACTION_NAMES, check_action

TASKS = sorted((Path(__file__).parents[1]).glob("*.yaml"))


def test_a_value_past_a_bound_by_rounding_is_the_bound():
    half_pi = math.pi / 2
    assert stages.within_bounds(0.3, 0.0, 1.0) == 0.3
    assert stages.within_bounds(1.5708, -half_pi, half_pi) == half_pi  # 3.7e-6 past
    assert stages.within_bounds(-1.5708, -half_pi, half_pi) == -half_pi
    slack = stages.BOUND_TOLERANCE * math.pi
    assert stages.within_bounds(half_pi + 1.5 * slack, -half_pi, half_pi) is None
    assert stages.within_bounds(math.nan, 0.0, 1.0) is None


def test_check_action_takes_a_rounded_bound_and_refuses_beyond():
    vector = check_action("shake", [0.8, 0.07, 1.5708])
    assert vector[2] == math.pi / 2 and vector[0] == 0.8
    with pytest.raises(tddp.TddpError, match=r"shake.shake_angle = 1.572 is outside"):
        check_action("shake", [0.8, 0.07, 1.572])


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.name)
def test_every_bundled_task_plans_inside_the_plugins_action_bounds(path):
    task = yaml.safe_load(path.read_text())
    checked = 0
    for stage, spec in task["stages"].items():
        for name, (low, high) in (spec.get("action") or {}).items():
            names = ALL_ACTION_NAMES[stage]
            plugin_low, plugin_high = ALL_ACTION_BOUNDS[stage][names.index(name)]
            for value in (low, high):
                bounded = stages.within_bounds(value, plugin_low, plugin_high)
                assert bounded is not None, (
                    f"{path.name}: {stage}.{name} bound {value} is outside the plugin's "
                    f"[{plugin_low}, {plugin_high}]"
                )
                assert np.isclose(bounded, value, atol=1e-4)
            checked += 1
    assert checked >= 3
