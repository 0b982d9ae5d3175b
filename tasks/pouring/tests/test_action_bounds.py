"""Action bounds: the environment checks every action against the task's own bounds with
tddp's one check (rounding past a bound is the bound), and every bundled task's skill
bounds lie inside the skills' own domains (so a plan at a task's bound is never refused)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import tddp
import yaml

from tddp_pouring import stages
from tddp_pouring.environment import check_action
from tddp_pouring.suite import task_file

TASKS = sorted((Path(__file__).parents[1]).glob("*.yaml"))


def test_a_value_past_a_skills_domain_by_rounding_is_its_bound():
    half_pi = math.pi / 2
    assert stages.within_bounds(0.3, 0.0, 1.0) == 0.3
    assert stages.within_bounds(1.5708, -half_pi, half_pi) == half_pi  # 3.7e-6 past
    assert stages.within_bounds(-1.5708, -half_pi, half_pi) == -half_pi
    slack = tddp.ACTION_TOLERANCE * math.pi  # one tolerance: tddp's
    assert stages.within_bounds(half_pi + 1.5 * slack, -half_pi, half_pi) is None
    assert stages.within_bounds(math.nan, 0.0, 1.0) is None


def test_check_action_uses_the_tasks_bounds_and_takes_rounding_as_the_bound():
    task = tddp.load_task(task_file("st5-skills"))  # shake_angle in [-1.5708, 1.5708]
    vector = check_action(task, "shake", [0.8, 0.07, 1.5708])
    assert vector[2] == 1.5708 and vector[0] == 0.8
    past = 1.5708 + 3.7e-6  # a planner's last step past the task's bound
    assert check_action(task, "shake", [0.8, 0.07, past])[2] == 1.5708
    with pytest.raises(tddp.TddpError, match=r"pouring: .*shake.shake_angle = 1.572 is outside"):
        check_action(task, "shake", [0.8, 0.07, 1.572])


def test_the_environment_refuses_what_its_task_does_not_allow():
    spec = yaml.safe_load(task_file("st5").read_text())
    narrow = copy.deepcopy(spec)
    narrow["stages"]["x0"]["action"] = {"h_g": [0.2, 0.3]}  # inside the old plugin range
    env = tddp.load_task(narrow).environment()
    try:
        env.reset(0)
        with pytest.raises(
            tddp.TddpError, match=r"x0.h_g = 0.1 is outside its bounds \[0.2, 0.3\]"
        ):
            env.step("x0", [0.1])
    finally:
        env.close()


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.name)
def test_every_bundled_task_plans_inside_the_skills_domains(path):
    task = yaml.safe_load(path.read_text())
    checked = 0
    for stage, spec in task["stages"].items():
        if stage not in stages.SKILL_ACTION_NAMES:
            continue
        for name, (low, high) in (spec.get("action") or {}).items():
            names = stages.SKILL_ACTION_NAMES[stage]
            domain_low, domain_high = stages.SKILL_ACTION_BOUNDS[stage][names.index(name)]
            for value in (low, high):
                bounded = stages.within_bounds(value, domain_low, domain_high)
                assert bounded is not None, (
                    f"{path.name}: {stage}.{name} bound {value} is outside the skill's "
                    f"[{domain_low}, {domain_high}]"
                )
                assert math.isclose(bounded, value, abs_tol=1e-4)
            checked += 1
    assert checked >= 2 or not any(s in task["stages"] for s in stages.SKILL_ACTION_NAMES)
