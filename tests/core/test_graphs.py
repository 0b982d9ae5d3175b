"""Bifurcations and selections: J and ∂J/∂a against closed form, central differences and
Monte Carlo; located errors in task files; the skill a planner selects."""

from __future__ import annotations

import re

import numpy as np
import pytest

import tddp


def quadratic(target: float, weight: float = 1.0) -> dict:
    return {"plugin": "quadratic", "target": {"y": target}, "weight": {"y": weight}}


def linear(a: float, b: float | None = None, c: float = 0.0, noise: float = 0.0) -> dict:
    block = {"plugin": "linear", "A": [[a]], "c": [c], "noise": [[noise]]}
    if b is not None:
        block["B"] = [[b]]
    return block


def bifurcating_task(probabilities: dict, noise: float = 0.0) -> tddp.Task:
    """start (x, u) -> mid (m = x + u) which branches with p(m, w) into s and f; s branches
    again with constant probabilities into s2 and f2 (nested weights)."""
    return tddp.load_task(
        {
            "name": "bifurcations",
            "stages": {
                "start": {"state": {"x": [-1, 1]}, "action": {"u": [-1, 1]}},
                "mid": {
                    "state": {"m": None},
                    "action": {"w": [-1, 1]},
                    "bifurcation": {"branches": ["s", "f"], "model": probabilities},
                },
                "s": {
                    "state": {"y": None},
                    "reward": quadratic(0.5),
                    "bifurcation": {
                        "branches": ["s2", "f2"],
                        "model": {"plugin": "linear", "A": [[0.0], [0.0]], "c": [0.6, 0.3]},
                    },
                },
                "f": {"state": {"y": None}, "reward": quadratic(-0.2, 2.0)},
                "s2": {"state": {"y": None}, "reward": quadratic(1.0)},
                "f2": {"state": {"y": None}, "reward": quadratic(0.0, 0.5)},
            },
            "processes": [
                {"from": ["start"], "to": "mid", "model": linear(1.0, 1.0, noise=noise)},
                {"from": ["mid"], "to": "s", "model": linear(1.0, 1.0, noise=noise)},
                {"from": ["mid"], "to": "f", "model": linear(1.0, -1.0, noise=noise)},
                {"from": ["s"], "to": "s2", "model": linear(2.0, c=0.1, noise=noise)},
                {"from": ["s"], "to": "f2", "model": linear(-1.0, noise=noise)},
            ],
        }
    )


CONSTANT = {"plugin": "linear", "A": [[0.0], [0.0]], "B": [[0.0], [0.0]], "c": [0.7, 0.5]}
# p_s = 0.5 + 0.4 m + 0.2 w, p_f = 0.5 - 0.3 m: depends on the state and the action.
VARYING = {"plugin": "linear", "A": [[0.4], [-0.3]], "B": [[0.2], [0.0]], "c": [0.5, 0.5]}


def closed_form(x: float, u: float, w: float, probabilities: dict) -> float:
    """J with zero noise: every belief is a point, every E[R] the reward itself."""
    m = x + u
    a, b, c = (np.array(probabilities[k], float).reshape(-1) for k in ("A", "B", "c"))
    p = np.clip(a * m + b * w + c, 0.0, 1.0)
    s, f = m + w, m - w
    s2, f2 = 2 * s + 0.1, -s
    j_s = -((s - 0.5) ** 2) + 0.6 * -((s2 - 1.0) ** 2) + 0.3 * -0.5 * f2**2
    j_f = -2.0 * (f + 0.2) ** 2
    return p[0] * j_s + p[1] * j_f


def evaluate(task, x, u, w):
    return task.evaluate("start", {"x": x}, {"start": {"u": u}, "mid": {"w": w}})


@pytest.mark.parametrize("probabilities", [CONSTANT, VARYING], ids=["constant", "varying"])
@pytest.mark.parametrize("point", [(0.1, 0.2, -0.3), (-0.4, 0.5, 0.4), (0.3, -0.6, 0.1)])
def test_value_matches_closed_form(probabilities, point):
    result = evaluate(bifurcating_task(probabilities), *point)
    assert result.value == pytest.approx(closed_form(*point, probabilities), abs=1e-12)


@pytest.mark.parametrize("probabilities", [CONSTANT, VARYING], ids=["constant", "varying"])
@pytest.mark.parametrize("point", [(0.1, 0.2, -0.3), (-0.4, 0.5, 0.4), (0.3, -0.6, 0.1)])
def test_gradient_matches_central_differences(probabilities, point):
    """∂J/∂u flows through p(m) and the branch values; ∂J/∂w through p and J_s, J_f."""
    task = bifurcating_task(probabilities, noise=0.01)
    x, u, w = point
    gradient = evaluate(task, x, u, w).gradient
    h = 1e-6
    du = (evaluate(task, x, u + h, w).value - evaluate(task, x, u - h, w).value) / (2 * h)
    dw = (evaluate(task, x, u, w + h).value - evaluate(task, x, u, w - h).value) / (2 * h)
    assert gradient["start"]["u"] == pytest.approx(du, abs=1e-7)
    assert gradient["mid"]["w"] == pytest.approx(dw, abs=1e-7)


def test_clipped_probabilities_have_no_gradient():
    """Where p_s = 0.5 + 0.4 m + 0.2 w exceeds 1 it is 1, and J no longer moves with it."""
    x, u, w = 0.9, 0.9, 0.2  # m = 1.8: p_s = 1.26 -> 1
    task = bifurcating_task(VARYING)
    assert evaluate(task, x, u, w).value == pytest.approx(closed_form(x, u, w, VARYING))
    h = 1e-6
    dw = (evaluate(task, x, u, w + h).value - evaluate(task, x, u, w - h).value) / (2 * h)
    assert evaluate(task, x, u, w).gradient["mid"]["w"] == pytest.approx(dw, abs=1e-7)


def test_certain_branches_are_the_deterministic_graph():
    """p_b = 1 for every branch is today's graph, where every successor happens."""
    ones = {"plugin": "linear", "A": [[0.0], [0.0]], "B": [[0.0], [0.0]], "c": [1.0, 1.0]}
    branched = bifurcating_task(ones)
    spec = branched.spec.model_copy(deep=True)
    for stage in spec.stages.values():
        stage.bifurcation = None
    spec.stages["s"].reward = None  # s2 and f2 are then weighted 0.6 and 0.3 no more
    plain = tddp.load_task(spec)
    spec_b = branched.spec.model_copy(deep=True)
    spec_b.stages["s"].bifurcation.model = {**ones, "B": None}
    del spec_b.stages["s"].bifurcation.model["B"]
    spec_b.stages["s"].reward = None
    both = tddp.load_task(spec_b)
    a, b = evaluate(plain, 0.2, 0.1, -0.2), evaluate(both, 0.2, 0.1, -0.2)
    assert a.value == pytest.approx(b.value, abs=1e-12)
    for stage, grads in a.gradient.items():
        assert grads == pytest.approx(b.gradient[stage], abs=1e-12)


def test_expected_value_agrees_with_sampled_branches():
    """J against a Monte Carlo estimate that samples the states through the noisy models
    and every branch as an independent event with its probability (Σ p ≥ 1 allowed).

    The bifurcation at ``mid`` depends on m, which is random: J evaluates p at the mean,
    so the probabilities here depend on the action only (exact). Tolerance: 4 standard
    errors of the estimate over 200 000 samples.
    """
    probabilities = {"plugin": "linear", "A": [[0.0], [0.0]], "B": [[0.3], [0.0]], "c": [0.5, 0.6]}
    noise = 0.04
    task = bifurcating_task(probabilities, noise=noise)
    x, u, w = 0.2, 0.1, -0.3
    value = evaluate(task, x, u, w).value
    rng = np.random.default_rng(0)
    n = 200_000
    sd = np.sqrt(noise)
    m = x + u + sd * rng.standard_normal(n)
    s = m + w + sd * rng.standard_normal(n)
    f = m - w + sd * rng.standard_normal(n)
    s2 = 2 * s + 0.1 + sd * rng.standard_normal(n)
    f2 = -s + sd * rng.standard_normal(n)
    take_s = rng.random(n) < 0.5 + 0.3 * w
    take_f = rng.random(n) < 0.6
    take_s2 = rng.random(n) < 0.6
    take_f2 = rng.random(n) < 0.3
    sampled = (
        take_s * (-((s - 0.5) ** 2) + take_s2 * -((s2 - 1.0) ** 2) + take_f2 * -0.5 * f2**2)
        + take_f * -2.0 * (f + 0.2) ** 2
    )
    error = sampled.std() / np.sqrt(n)
    assert abs(sampled.mean() - value) < 4 * error


def skills_task() -> tddp.Task:
    """start selects skill a (y = x + u, best near y = 0.5) or skill b (y = x + v, best near
    y = -0.5); u, v ∈ [-0.3, 0.3]. Skill a is the better one exactly where x > 0."""
    return tddp.load_task(
        {
            "name": "two-skills",
            "stages": {
                "start": {"state": {"x": [-1, 1]}, "select": ["a", "b"]},
                "a": {"state": {"xa": None}, "action": {"u": [-0.3, 0.3]}},
                "b": {"state": {"xb": None}, "action": {"v": [-0.3, 0.3]}},
                "ya": {"state": {"y": None}, "reward": quadratic(0.5)},
                "yb": {"state": {"y": None}, "reward": quadratic(-0.5)},
            },
            "processes": [
                {"from": ["start"], "to": "a", "model": linear(1.0)},
                {"from": ["start"], "to": "b", "model": linear(1.0)},
                {"from": ["a"], "to": "ya", "model": linear(1.0, 1.0)},
                {"from": ["b"], "to": "yb", "model": linear(1.0, 1.0)},
            ],
        }
    )


def test_selection_evaluates_the_chosen_skill_only():
    task = skills_task()
    result = task.evaluate("start", {"x": 0.1}, {"a": {"u": 0.2}}, selections={"start": "a"})
    assert result.value == pytest.approx(-((0.1 + 0.2 - 0.5) ** 2))
    assert result.gradient == {"a": {"u": pytest.approx(-2 * (0.1 + 0.2 - 0.5))}}
    assert "yb" not in result.beliefs
    with pytest.raises(tddp.TddpError, match="planning from 'start' chooses the actions of"):
        task.evaluate("start", {"x": 0.1}, {"b": {"v": 0.2}}, selections={"start": "a"})
    with pytest.raises(tddp.TddpError, match=r"no selection given for 'start' \(one of"):
        task.evaluate("start", {"x": 0.1}, {"a": {"u": 0.2}})
    with pytest.raises(tddp.TddpError, match="selects one of"):
        task.evaluate("start", {"x": 0.1}, {"a": {"u": 0.2}}, selections={"start": "c"})


@pytest.mark.parametrize("planner", ["gd", "cma", "ilqr"])
def test_planner_selects_the_better_skill_and_its_parameters(planner):
    """40 start states away from the tie at x = 0: the right skill in ≥ 95 % of them and,
    with it, the best continuous parameter clip(±0.5 − x, −0.3, 0.3) within 0.01."""
    task = skills_task()
    block = {"plugin": planner}
    starts = np.concatenate([np.linspace(-0.95, -0.05, 20), np.linspace(0.05, 0.95, 20)])
    right = 0
    for i, x in enumerate(starts):
        plan = task.plan("start", {"x": x}, seed=i, planner=task.planner(block))
        skill = "a" if x > 0 else "b"
        if plan.selections == {"start": skill}:
            right += 1
            name = "u" if skill == "a" else "v"
            best = np.clip((0.5 if skill == "a" else -0.5) - x, -0.3, 0.3)
            assert plan.actions[skill][name] == pytest.approx(best, abs=0.01)
        assert set(plan.info["selection_values"]) == {"start=a", "start=b"}
    assert right / len(starts) >= 0.95


@pytest.mark.parametrize("probabilities", [CONSTANT, VARYING], ids=["constant", "varying"])
def test_ilqr_plans_through_bifurcations(probabilities):
    """ilqr's plan is at least as good as gd's (within 1e-6) on the nested bifurcations."""
    task = bifurcating_task(probabilities, noise=0.01)
    for seed, x in enumerate([-0.5, 0.1, 0.6]):
        ilqr = task.plan("start", {"x": x}, seed=seed, planner=task.planner({"plugin": "ilqr"}))
        gd = task.plan(
            "start", {"x": x}, seed=seed, planner=task.planner({"plugin": "gd", "noise": False})
        )
        assert ilqr.planner == "ilqr" and ilqr.value >= ilqr.info["start"]
        assert ilqr.value >= gd.value - 1e-6


def nested_selection_task() -> dict:
    data = skills_task().spec.model_dump(by_alias=True)
    data["stages"]["a"]["select"] = ["ya"]
    return data


def test_selection_choices_skip_nested_selections_of_skills_not_chosen():
    task = tddp.load_task(nested_selection_task())
    assert task.selection_choices("start") == [{"start": "a", "a": "ya"}, {"start": "b"}]


def write(tmp_path, text: str):
    path = tmp_path / "task.yaml"
    path.write_text(text)
    return path


BASE = """\
name: graph
stages:
  start:
    state: {{x: [-1, 1]}}
    action: {{u: [-1, 1]}}
{extra}
  s:
    state: {{y: null}}
  f:
    state: {{y: null}}
processes:
  - {{from: [start], to: s, model: {{plugin: linear, A: [[1.0]], B: [[1.0]]}}}}
  - {{from: [start], to: f, model: {{plugin: linear, A: [[1.0]], B: [[1.0]]}}}}
"""


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            "    bifurcation: {branches: [s, g], model: {plugin: linear, A: [[0], [0]]}}",
            r"task\.yaml:6: stages\.start\.bifurcation\.branches\[1\]: unknown successor: "
            r"stage 'g' does not exist",
        ),
        (
            "    bifurcation: {branches: [s, f]}",
            r"task\.yaml:6: stages\.start\.bifurcation: .*needs a probabilities model",
        ),
        (
            "    select: []",
            r"task\.yaml:6: stages\.start\.select: .*a selection needs at least one skill",
        ),
        (
            "    select: [s, start]",
            r"task\.yaml:6: stages\.start\.select\[1\]: unknown successor: stage 'start' is "
            r"not produced by a process from 'start'",
        ),
        (
            "    select: [s]\n    bifurcation: {branches: [f], model: {plugin: linear, A: [[0]]}}",
            r"task\.yaml:3: stages\.start: .*either selects its successor",
        ),
        (
            "    bifurcation: {branches: [s, f], model: {plugin: linear, A: [[0]]}}",
            r"task\.yaml:6: stages\.start\.bifurcation\.model.*",
        ),
    ],
    ids=["unknown-successor", "model-missing", "no-skills", "not-a-successor", "both", "shape"],
)
def test_located_errors(tmp_path, extra, message):
    with pytest.raises(tddp.ValidationError) as caught:
        tddp.load_task(write(tmp_path, BASE.format(extra=extra)))
    assert any(re.search(message, p) for p in caught.value.problems), caught.value.problems


def test_branches_must_not_share_stages(tmp_path):
    text = BASE.format(extra="    select: [s, f]") + (
        "  - {from: [s, f], to: end, model: {plugin: linear, A: [[1.0, 1.0]]}}\n"
    )
    text = text.replace("processes:", "  end:\n    state: {y: null}\nprocesses:")
    with pytest.raises(tddp.ValidationError, match="both lead to end"):
        tddp.load_task(write(tmp_path, text))


def retry_task(visits: int = 3) -> dict:
    """grasp (force f) -> attempt, which succeeds with p = 0.3 + 0.5 f (into held) or fails
    with 1 − p (into dropped, which leads back to grasp: a retry, at most ``visits``)."""
    return {
        "name": "retry",
        "stages": {
            "grasp": {"state": {"g": [-1, 1]}, "action": {"f": [0, 1]}},
            "attempt": {
                "state": {"g": None},
                "bifurcation": {
                    "branches": ["held", "dropped"],
                    "model": {"plugin": "linear", "A": [[0.0], [0.0]], "c": [0.3, 0.7]},
                },
            },
            "held": {"state": {"y": None}, "reward": quadratic(1.0)},
            "dropped": {"state": {"y": None}, "reward": quadratic(0.0, 0.1)},
        },
        "processes": [
            {"from": ["grasp"], "to": "attempt", "model": linear(1.0, 1.0)},
            {"from": ["attempt"], "to": "held", "model": linear(1.0)},
            {"from": ["attempt"], "to": "dropped", "model": linear(1.0)},
            {"from": ["dropped"], "to": "grasp", "model": linear(0.5), "visits": visits},
        ],
    }


def test_loop_unrolls_into_a_tree_with_its_visit_bound():
    task = tddp.load_task(retry_task(3))
    assert task.stages == [
        "grasp", "attempt", "held", "dropped",
        "grasp#2", "attempt#2", "held#2", "dropped#2",
        "grasp#3", "attempt#3", "held#3", "dropped#3",
    ]  # fmt: skip
    graph = task.graph
    assert graph.producer["grasp#2"].inputs == ("dropped",)
    assert "grasp#4" not in graph.stages and not graph.consumers["dropped#3"]
    # The copies share their original's models (one model learns from every visit).
    assert graph.producer["attempt#3"].model is graph.producer["attempt"].model
    assert graph.branchings["attempt#2"].branches == ("held#2", "dropped#2")


def test_unrolled_loop_value_and_gradient():
    """J of three visits in closed form: each visit k is reached with 0.7^(k-1), its
    state g_k = 0.5 (g_(k-1) + f_(k-1)) and its rewards weighted by 0.3 and 0.7."""
    task = tddp.load_task(retry_task(3))
    forces = {"grasp": 0.2, "grasp#2": 0.5, "grasp#3": 0.9}

    def value(g0: float, f: dict) -> float:
        total, reach, g = 0.0, 1.0, g0
        for name in ["grasp", "grasp#2", "grasp#3"]:
            y = g + f[name]  # attempt = held = dropped
            total += reach * (0.3 * -((y - 1.0) ** 2) + 0.7 * -0.1 * y**2)
            reach, g = reach * 0.7, 0.5 * y  # the retry starts from 0.5 · dropped
        return total

    actions = {s: {"f": f} for s, f in forces.items()}
    result = task.evaluate("grasp", {"g": 0.1}, actions)
    assert result.value == pytest.approx(value(0.1, forces), abs=1e-12)
    h = 1e-6
    for name in forces:
        up, down = dict(forces), dict(forces)
        up[name] += h
        down[name] -= h
        numeric = (value(0.1, up) - value(0.1, down)) / (2 * h)
        assert result.gradient[name]["f"] == pytest.approx(numeric, abs=1e-7)


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda t: t["processes"][3].pop("visits"),
            r"Circular dependencies .*mark the process that leads back .* visits: N",
        ),
        (
            lambda t: t["processes"][1].update(visits=3),
            r"processes\[1\]\.visits: a loop leads back to an earlier stage, but 'held'",
        ),
        (
            lambda t: t["processes"][3].update(visits=1),
            r"processes\[3\]\.visits: .*greater than or equal to 2",
        ),
    ],
    ids=["no-bound", "forward", "one-visit"],
)
def test_loop_errors(change, message):
    data = retry_task()
    change(data)
    with pytest.raises(tddp.ValidationError) as caught:
        tddp.load_task(data)
    assert any(re.search(message, p) for p in caught.value.problems), caught.value.problems


# -- select: N, the count form ------------------------------------------------------------------


def counted_skills(count=2) -> dict:
    """skills_task with ``select: N``: the skills are start's successors in process order."""
    data = skills_task().spec.model_dump(by_alias=True, exclude_none=True)
    data["stages"]["start"]["select"] = count
    return data


def test_a_count_selects_among_the_successors_in_process_order():
    task = tddp.load_task(counted_skills())
    assert task.graph.branchings["start"].branches == ("a", "b")
    assert task.selection_choices("start") == [{"start": "a"}, {"start": "b"}]
    named = skills_task()
    for x in (-0.6, 0.4):
        plan = task.plan("start", {"x": x}, seed=0)
        assert plan.selections == named.plan("start", {"x": x}, seed=0).selections
        assert plan.selections == {"start": "a" if x > 0 else "b"}
    # The order is the processes': listing b's process first makes b choice 0.
    data = counted_skills()
    data["processes"][0], data["processes"][1] = data["processes"][1], data["processes"][0]
    assert tddp.load_task(data).graph.branchings["start"].branches == ("b", "a")


def test_the_count_form_from_python_is_the_same_task():
    spec = skills_task().spec.model_copy(deep=True)
    spec.stages["start"] = tddp.Stage(state={"x": (-1, 1)}, select=2)
    task = tddp.load_task(spec)
    assert task.graph.branchings["start"].branches == ("a", "b")
    result = task.evaluate("start", {"x": 0.1}, {"a": {"u": 0.2}}, selections={"start": "a"})
    assert result.value == pytest.approx(-((0.1 + 0.2 - 0.5) ** 2))


COUNT_BASE = """\
name: graph
stages:
  start:
    state: {{x: [-1, 1]}}
{extra}
  s:
    state: {{y: null}}
  f:
    state: {{y: null}}
processes:
  - {{from: [start], to: s, model: {{plugin: linear, A: [[1.0]]}}}}
  - {{from: [start], to: f, model: {{plugin: linear, A: [[1.0]]}}}}
"""


@pytest.mark.parametrize(
    "extra, message",
    [
        (
            "    select: 1",
            r"task\.yaml:5: stages\.start\.select: .*a count of choices must be at least 2",
        ),
        ("    select: 0", r"task\.yaml:5: stages\.start\.select: .*at least 2, got 0"),
        (
            "    select: 3",
            r"task\.yaml:5: stages\.start\.select: select: 3 choices, but 'start' has 2 "
            r"successors \(s, f\)",
        ),
        ("    select: true", r"task\.yaml:5: stages\.start\.select: .*a list of successor stages"),
        ("    select: 2.5", r"task\.yaml:5: stages\.start\.select: .*a list of successor stages"),
        ("    select: two", r"task\.yaml:5: stages\.start\.select: .*got 'two'"),
    ],
    ids=["one", "zero", "too-many", "bool", "float", "text"],
)
def test_count_errors_are_located(tmp_path, extra, message):
    with pytest.raises(tddp.ValidationError) as caught:
        tddp.load_task(write(tmp_path, COUNT_BASE.format(extra=extra)))
    assert any(re.search(message, p) for p in caught.value.problems), caught.value.problems


def test_a_count_inside_a_loop_counts_each_copys_successors():
    data = retry_task(2)
    del data["stages"]["attempt"]["bifurcation"]
    data["stages"]["attempt"]["select"] = 2
    task = tddp.load_task(data)
    assert task.graph.branchings["attempt"].branches == ("held", "dropped")
    assert task.graph.branchings["attempt#2"].branches == ("held#2", "dropped#2")
