"""StepGD / PlanGD on linear-quadratic graphs whose optimum is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import branch_merge_task, chain_task, linear_block, stage_block
from scipy.optimize import lsq_linear

import tddp
from tddp.plugins.planners.gd.config import GradientConfig as PlanGDOptions
from tddp.plugins.planners.gd.joint import (
    ADADELTA_LENGTHS,
    candidate_directions,
    joint_step_gd,
)
from tddp.plugins.planners.gd.plan import initial_guess, make_criteria, plan_gd
from tddp.plugins.planners.gd.references import ReferenceSearch
from tddp.plugins.planners.gd.step import (
    EXTRAPOLATION,
    AdaDelta,
    criterion_rule,
    evaluate_point,
    reference_directions,
    rescore,
    step_gd,
)


def closed_form_optimum(task, stage, state):
    """Linear models and quadratic rewards: x̄_s = M_s a + m_s is affine and the covariances
    do not depend on a, so max J is a bounded linear least-squares problem."""
    problem = task.problem(stage, task.belief(stage, state))
    base = np.vstack([np.zeros(problem.dim), np.eye(problem.dim)])
    rollout = problem.evaluate(base, gradient=False).rollout
    rows, rhs = [], []
    for name in rollout.stages:
        reward = task.graph.stages[name].reward
        if reward is None:
            continue
        means = rollout.means[name]
        root = np.sqrt(reward.weight)[:, None]
        rows.append(root * (means[1:] - means[0]).T)
        rhs.append(root[:, 0] * (reward.target - means[0]))
    solution = lsq_linear(
        np.vstack(rows),
        np.concatenate(rhs),
        bounds=(problem.bounds[:, 0], problem.bounds[:, 1]),
        tol=1e-12,
    )
    value = problem.evaluate(solution.x[None], gradient=False).value[0]
    return problem, solution.x, float(value)


def two_branch_task(seed=0):
    """root -> left and root -> right, both rewarded; left has its own action -> leaf."""
    rng = np.random.default_rng(seed)
    return {
        "name": "two-branch",
        "stages": {
            "root": stage_block(rng, "root", 2, 2, reward=False, bounded=True),
            "left": stage_block(rng, "left", 2, 1),
            "right": stage_block(rng, "right", 2, 0),
            "leaf": stage_block(rng, "leaf", 1, 0),
        },
        "processes": [
            {"from": ["root"], "to": "left", "model": linear_block(rng, 2, 2, 2)},
            {"from": ["root"], "to": "right", "model": linear_block(rng, 2, 2, 2)},
            {"from": ["left"], "to": "leaf", "model": linear_block(rng, 1, 2, 1)},
        ],
        "evaluation": {"kind": "sum"},
        "planner": {"plugin": "random"},
    }


def widen_actions(spec, low=-4.0, high=4.0):
    for stage in spec["stages"].values():
        for name in stage.get("action", {}):
            stage["action"][name] = [low, high]
    return spec


PLANNERS = {
    "gd": {"plugin": "gd", "step_rule": "linesearch"},
    "gd-sequential": {"plugin": "gd", "step_rule": "linesearch", "sweep": "sequential"},
    "cma": {"plugin": "cma", "budget": 3000},
    "ilqr": {"plugin": "ilqr"},
}
#: Run to convergence: some chains are ill-conditioned for a first-order method.
CONVERGED = {
    "gd": {"plugin": "gd", "max_iterations": 200, "tolerance": 0.0},
    "gd-sequential": {
        "plugin": "gd",
        "max_iterations": 200,
        "tolerance": 0.0,
        "sweep": "sequential",
    },
    "cma": {"plugin": "cma", "budget": 3000},
    "ilqr": {"plugin": "ilqr"},
}


@pytest.mark.parametrize("planner", CONVERGED.values(), ids=list(CONVERGED))
@pytest.mark.parametrize("n_stages,seed", [(3, 1), (6, 4), (10, 2), (10, 7)])
def test_lq_chain_reaches_the_closed_form_optimum(planner, n_stages, seed):
    task = tddp.load_task(widen_actions(chain_task(seed=seed, n_stages=n_stages)))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    problem, optimum, best = closed_form_optimum(task, "s0", state)
    assert problem.dim > 0
    assert np.all(np.abs(optimum) < 3.9), "the optimum should be interior here"
    assert any(not task.graph.stages[s].action_dim for s in task.stages[:-1])
    plan = task.plan("s0", state, seed=seed, planner=task.planner(planner))
    assert plan.value == pytest.approx(best, abs=1e-3)
    assert plan.value <= best + 1e-9


@pytest.mark.parametrize("planner", PLANNERS.values(), ids=list(PLANNERS))
def test_optimum_on_a_bound(planner):
    task = tddp.load_task(
        {
            "name": "bound",
            "stages": {
                "a": {"state": {"p": [-1, 1]}, "action": {"u": [-0.5, 0.5], "v": [-1, 1]}},
                "b": {
                    "state": {"p": None, "q": None},
                    "reward": {"plugin": "quadratic", "target": {"p": 2.0, "q": 0.3}},
                },
            },
            "processes": [
                {
                    "from": ["a"],
                    "to": "b",
                    "model": {
                        "plugin": "linear",
                        "A": [[1.0], [0.0]],
                        "B": [[1.0, 0.0], [0.0, 1.0]],
                    },
                }
            ],
        }
    )
    problem, optimum, best = closed_form_optimum(task, "a", [0.0])
    np.testing.assert_allclose(optimum, [0.5, 0.3], atol=1e-9)
    plan = task.plan("a", {"p": 0.0}, seed=0, planner=task.planner(planner))
    assert plan.actions["a"]["u"] == pytest.approx(0.5, abs=1e-6)
    assert plan.value == pytest.approx(best, abs=1e-3)


@pytest.mark.parametrize("planner", PLANNERS.values(), ids=list(PLANNERS))
@pytest.mark.parametrize("build", [two_branch_task, branch_merge_task], ids=["branch", "merge"])
def test_branches_and_merges(planner, build):
    task = tddp.load_task(build(seed=5))
    state = np.zeros(task.graph.stages["root"].dim)
    _, _, best = closed_form_optimum(task, "root", state)
    plan = task.plan("root", state, seed=1, planner=task.planner(planner))
    assert plan.value == pytest.approx(best, abs=1e-3)


def test_step_gd_tries_every_candidate_in_one_batch_and_never_gets_worse():
    task = tddp.load_task(branch_merge_task(seed=2))
    problem = task.problem("root", task.belief("root", [0.1, -0.2]))
    options = PlanGDOptions(tries=4)
    search = ReferenceSearch(task.graph)
    rng = np.random.default_rng(0)
    search.prepare(["root", *task.graph.descendants("root")], {}, rng)
    criterion = problem.criterion
    point = evaluate_point(problem, problem.random(rng, 1)[0], criterion)
    calls = []
    original = problem.evaluate

    def counting(flat, *args, **kwargs):
        calls.append(len(flat))
        return original(flat, *args, **kwargs)

    problem.evaluate = counting
    new, evaluations = step_gd(problem, criterion, point, options, search)
    # One call per action stage, each with (1 gradient + 2 references) × 4 step sizes.
    assert calls == [12] * len(problem.plan_stages)
    assert evaluations == 12 * len(problem.plan_stages)
    assert new.value > point.value
    again, _ = step_gd(problem, criterion, new, options, search)
    assert again.value >= new.value


def test_reference_directions_are_the_value_function_gradient():
    task = tddp.load_task(branch_merge_task(seed=3))
    problem = task.problem("root", task.belief("root", [0.0, 0.0]))
    rng = np.random.default_rng(1)
    search = ReferenceSearch(task.graph)
    search.prepare(["root", *task.graph.descendants("root")], {}, rng)
    point = evaluate_point(problem, problem.random(rng, 1)[0], problem.criterion)
    directions = reference_directions(problem, point, "root", search, 2)
    # ∂E[V_o]/∂a over the outputs of the processes root feeds, with the rank-i reference.
    for rank in range(2):
        outputs = {p.output for p in task.graph.consumers["root"]}
        from tddp.plugins.planners.gd.references import ReferenceCriterion

        criterion = ReferenceCriterion(
            {o: search.best(o, rank) for o in outputs},
            {o: search.weight_matrix(o) for o in outputs},
        )

        def one_step(a, criterion=criterion):
            # Only the processes out of root: later stages' terms are left out.
            return problem.evaluate(a[None], criterion, gradient=False).value[0]

        actions = point.actions.copy()
        where = problem.slices["root"]
        numeric = np.zeros(where.stop - where.start)
        for i in range(numeric.size):
            e = np.zeros(problem.dim)
            e[where.start + i] = 1e-6
            numeric[i] = (one_step(actions + e) - one_step(actions - e)) / 2e-6
        np.testing.assert_allclose(directions[rank], numeric, rtol=1e-5, atol=1e-7)


def test_initial_guess_prefers_a_good_database_sequence():
    task = tddp.load_task(widen_actions(chain_task(seed=0, n_stages=6)))
    problem, optimum, _ = closed_form_optimum(task, "s0", [0.3] * task.graph.stages["s0"].dim)

    class Store:
        def best_episodes(self, k, min_reward=None):
            return [type("Row", (), {"id": 7})()]

        def actions_from(self, episode, stages):
            return problem.split(optimum)

        def observations(self, episode):
            return {}

    rng = np.random.default_rng(0)
    guess, info = initial_guess(problem, problem.criterion, rng, Store(), samples=5)
    np.testing.assert_allclose(guess, optimum)
    assert info["database_candidates"] == 1 and info["from_database"]
    assert info["candidates"] == 5
    np.testing.assert_allclose(info["initial"], optimum)
    guess, info = initial_guess(problem, problem.criterion, rng, None, samples=5)
    assert info["database_candidates"] == 0 and not np.allclose(guess, optimum)


def test_plan_gd_runs_the_criteria_in_order_and_keeps_the_best():
    task = tddp.load_task(chain_task(seed=4, n_stages=5))
    state = [0.0] * task.graph.stages["s0"].dim
    problem = task.problem("s0", task.belief("s0", state))
    rng = np.random.default_rng(2)
    search = ReferenceSearch(task.graph)
    search.prepare(["s0", *task.graph.descendants("s0")], {"s0": np.zeros(len(state))}, rng)
    options = PlanGDOptions()
    criteria = make_criteria(problem, options.criteria, search)
    assert [name for name, _ in criteria] == list(options.criteria)
    assert criteria[0][1] is criteria[1][1] and criteria[2][1] is problem.criterion
    start = problem.random(rng, 1)[0]
    result = plan_gd(problem, criteria, start, options, rng, search)
    assert [h["criterion"] for h in result.history] == list(options.criteria)
    values = [h["evaluation"] for h in result.history]
    assert result.value == pytest.approx(max(values + [result.value]))
    first = problem.evaluate(start[None], gradient=False).value[0]
    assert result.value >= first
    assert np.all(result.actions >= problem.bounds[:, 0])
    assert np.all(result.actions <= problem.bounds[:, 1])


@pytest.mark.parametrize("bad", [("sum", "ref"), ("nope",), ()])
def test_options_reject_bad_criteria(bad):
    with pytest.raises(tddp.TddpError):
        PlanGDOptions(criteria=bad)


def test_options_reject_unknown_step_rule():
    with pytest.raises(tddp.TddpError, match="step_rule"):
        PlanGDOptions(step_rule="newton")


@pytest.mark.parametrize("sweep", ["joint", "sequential"])
@pytest.mark.parametrize("rule", ["fixed", "adadelta"])
def test_other_step_rules_improve_from_random(rule, sweep):
    task = tddp.load_task(chain_task(seed=1, n_stages=6))
    state = [0.3] * task.graph.stages["s0"].dim
    problem, _, best = closed_form_optimum(task, "s0", state)
    block = {"plugin": "gd", "step_rule": rule, "sweep": sweep}
    plan = task.plan("s0", state, seed=0, planner=task.planner(block))
    start = problem.evaluate(problem.random(np.random.default_rng(0), 50), gradient=False)
    assert plan.value > start.value.max()
    assert plan.value == pytest.approx(best, abs=0.05)


@pytest.mark.parametrize("sweep", ["joint", "sequential"])
@pytest.mark.parametrize("n_stages,seed", [(6, 4), (6, 7), (10, 2)])
def test_default_gd_reaches_the_closed_form_optimum_at_the_default_iteration_cap(
    n_stages, seed, sweep
):
    task = tddp.load_task(widen_actions(chain_task(seed=seed, n_stages=n_stages)))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    _, _, best = closed_form_optimum(task, "s0", state)
    block = {"plugin": "gd", "sweep": sweep}
    plan = task.plan("s0", state, seed=seed, planner=task.planner(block))
    assert plan.value == pytest.approx(best, abs=1e-3)
    assert plan.value <= best + 1e-9


def test_pattern_moves_close_the_gap_that_stage_wise_steps_leave_in_a_coupled_valley():
    task = tddp.load_task(widen_actions(chain_task(seed=4, n_stages=6)))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    _, _, best = closed_form_optimum(task, "s0", state)
    gaps = {}
    for extrapolate in (True, False):
        block = {"plugin": "gd", "extrapolate": extrapolate, "sweep": "sequential"}
        planner = task.planner(block)
        gaps[extrapolate] = best - task.plan("s0", state, seed=4, planner=planner).value
    assert gaps[True] < 1e-3 < gaps[False]


def test_rescore_equals_a_new_forward_pass_under_the_other_criterion():
    task = tddp.load_task(branch_merge_task(seed=2))
    problem = task.problem("root", task.belief("root", [0.1, -0.2]))
    rng = np.random.default_rng(3)
    search = ReferenceSearch(task.graph)
    search.prepare(["root", *task.graph.descendants("root")], {}, rng)
    reference = search.criterion(list(task.graph.descendants("root")))
    # A point taken out of a batch, as StepGD keeps it.
    candidates = problem.random(rng, 5)
    batch = _batched_point(problem, candidates, reference, 3)
    again = rescore(problem, batch, problem.criterion)
    fresh = evaluate_point(problem, candidates[3], problem.criterion)
    assert again.value == pytest.approx(fresh.value, rel=1e-12, abs=1e-12)
    for stage, gradient in fresh.gradient.items():
        np.testing.assert_allclose(again.gradient[stage], gradient, rtol=1e-10, atol=1e-12)
    for stage, mean in fresh.means.items():
        np.testing.assert_allclose(again.means[stage], mean, rtol=1e-12, atol=1e-12)


def _batched_point(problem, candidates, criterion, i):
    from tddp.plugins.planners.gd.step import _point

    return _point(candidates, problem.evaluate(candidates, criterion), i)


def test_step_gd_puts_the_pattern_moves_in_the_first_stage_batch():
    task = tddp.load_task(widen_actions(chain_task(seed=1, n_stages=6)))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    problem, optimum, _ = closed_form_optimum(task, "s0", state)
    options = PlanGDOptions(tries=4)
    start = optimum + 0.3
    point = evaluate_point(problem, start, problem.criterion)
    calls = []
    original = problem.evaluate

    def counting(flat, *args, **kwargs):
        calls.append(flat.copy())
        return original(flat, *args, **kwargs)

    problem.evaluate = counting
    move = (optimum - start) / 4.0  # 4× this move lands on the optimum
    new, _ = step_gd(problem, problem.criterion, point, options, extrapolate=move)
    stages = len(problem.plan_stages)
    assert [len(c) for c in calls] == [4 + len(EXTRAPOLATION)] + [4] * (stages - 1)
    np.testing.assert_allclose(calls[0][-1], problem.clip(start + 4.0 * move))
    # The pattern move wins the first batch; the stages after it only refine it.
    assert new.value >= problem.evaluate(optimum[None], gradient=False).value[0] - 1e-9


@pytest.mark.parametrize("sweep", ["joint", "sequential"])
def test_hybrid_runs_adadelta_then_fine_tunes_the_best_plan_with_the_line_search(sweep):
    options = PlanGDOptions(sweep=sweep)
    assert options.step_rule == "hybrid"
    names = options.criteria
    rules = [criterion_rule(options, j == len(names) - 1) for j in range(len(names))]
    assert rules == ["adadelta"] * (len(names) - 1) + ["linesearch"]
    task = tddp.load_task(widen_actions(chain_task(seed=2, n_stages=6)))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    problem = task.problem("s0", task.belief("s0", state))
    sizes = []
    original = problem.evaluate

    def counting(flat, *args, **kwargs):
        sizes.append(len(flat))
        return original(flat, *args, **kwargs)

    problem.evaluate = counting
    rng = np.random.default_rng(0)
    search = ReferenceSearch(task.graph)
    search.prepare(["s0", *task.graph.descendants("s0")], {"s0": state}, rng)
    criteria = make_criteria(problem, names, search)
    result = plan_gd(problem, criteria, problem.random(rng, 1)[0], options, rng, search)
    # Sequential, AdaDelta: one step per candidate direction (1 + 2 references); the line
    # search: `tries` sizes per direction, plus the pattern moves in a sweep's first batch.
    # Joint: AdaDelta steps whole and shortened; the line search's directions scaled per
    # stage and jointly.
    if sweep == "sequential":
        adadelta, line_search = 3, 3 * options.tries
    else:
        adadelta, line_search = 3 * ADADELTA_LENGTHS, 2 * 3 * options.tries
    first_fine = sizes.index(line_search)
    assert set(sizes[1:first_fine]) <= {1, adadelta}
    assert adadelta in sizes[1:first_fine]
    assert set(sizes[first_fine:]) <= {line_search, line_search + len(EXTRAPOLATION)}
    # The last criterion starts from the best plan of the others, without restart noise.
    before = max(h["evaluation"] for h in result.history[:-1])
    assert result.history[-1]["start"] == before
    assert result.value >= before


@pytest.mark.parametrize("rule", ["linesearch", "adadelta", "fixed"])
def test_a_joint_sweep_is_one_evaluation_a_sequential_one_is_one_per_action_stage(rule):
    task = tddp.load_task(chain_task(seed=3, n_stages=12, action_every=1))
    problem = task.problem("s0", task.belief("s0", [0.3] * task.graph.stages["s0"].dim))
    rng = np.random.default_rng(0)
    search = ReferenceSearch(task.graph)
    search.prepare(["s0", *task.graph.descendants("s0")], {}, rng)
    point = evaluate_point(problem, problem.random(rng, 1)[0], problem.criterion)
    calls = {}
    original = problem.evaluate

    def counting(flat, *args, **kwargs):
        calls[sweep] += 1
        return original(flat, *args, **kwargs)

    problem.evaluate = counting
    for sweep, function in (("joint", joint_step_gd), ("sequential", step_gd)):
        calls[sweep] = 0
        options = PlanGDOptions(step_rule=rule, sweep=sweep)
        adadelta = AdaDelta.start(problem.dim, 0.95, 1e-3) if rule == "adadelta" else None
        scales = {s: options.initial_step for s in problem.plan_stages}
        new, _ = function(
            problem, problem.criterion, point, options, search, adadelta, scales, rule
        )
        assert new.value >= point.value  # a sweep never makes the plan worse
    assert calls == {"joint": 1, "sequential": len(problem.plan_stages)}
    assert len(problem.plan_stages) == 11


def test_joint_reference_directions_equal_the_per_stage_ones():
    task = tddp.load_task(branch_merge_task(seed=4))
    problem = task.problem("root", task.belief("root", [0.1, -0.2]))
    rng = np.random.default_rng(2)
    search = ReferenceSearch(task.graph, points=3)
    search.prepare(["root", *task.graph.descendants("root")], {}, rng)
    point = evaluate_point(problem, problem.random(rng, 1)[0], problem.criterion)
    count = 4  # more than the points: the last point repeats, as in ``best``
    joint = candidate_directions(problem, point, search, count)
    np.testing.assert_array_equal(joint[0], problem.join(point.gradient)[0])
    for stage in problem.plan_stages:
        expected = reference_directions(problem, point, stage, search, count)
        np.testing.assert_allclose(joint[1:, problem.slices[stage]], expected, rtol=1e-12)


def test_with_one_action_stage_both_sweeps_make_the_same_plan():
    task = tddp.load_task(chain_task(seed=5, n_stages=4, action_every=10))
    state = [0.3] * task.graph.stages["s0"].dim
    assert len(task.problem("s0", task.belief("s0", state)).plan_stages) == 1
    plans = [
        task.plan("s0", state, seed=2, planner=task.planner({"plugin": "gd", "sweep": sweep}))
        for sweep in ("joint", "sequential")
    ]
    np.testing.assert_array_equal(plans[0].vector, plans[1].vector)
    assert plans[0].value == plans[1].value


def test_options_reject_unknown_reference_form():
    with pytest.raises(tddp.TddpError, match="reference"):
        PlanGDOptions(reference="two_step")


def test_one_step_points_carry_the_unchained_gradient_fresh_and_rescored():
    task = tddp.load_task(branch_merge_task(seed=2))
    problem = task.problem("root", task.belief("root", [0.1, -0.2]))
    rng = np.random.default_rng(4)
    search = ReferenceSearch(task.graph)
    search.prepare(["root", *task.graph.descendants("root")], {}, rng)
    below = list(task.graph.descendants("root"))
    one_step = search.criterion(below, "one_step", list(problem.plan_stages))
    chained = search.criterion(below, "chained")
    actions = problem.random(rng, 1)[0]
    fresh = evaluate_point(problem, actions, one_step)
    direct = one_step.direct_gradient(task.graph, fresh.rollout)
    again = rescore(problem, evaluate_point(problem, actions, problem.criterion), one_step)
    for stage in problem.plan_stages:
        np.testing.assert_allclose(fresh.gradient[stage], direct[stage][0], rtol=1e-12)
        np.testing.assert_allclose(again.gradient[stage], direct[stage][0], rtol=1e-12)
    assert again.value == pytest.approx(fresh.value, rel=1e-12)
    whole = evaluate_point(problem, actions, chained)
    assert not np.allclose(problem.join(whole.gradient), problem.join(fresh.gradient))


@pytest.mark.parametrize("sweep", ["joint", "sequential"])
def test_one_step_references_still_reach_the_closed_form_optimum(sweep):
    task = tddp.load_task(widen_actions(chain_task(seed=2, n_stages=6)))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    _, _, best = closed_form_optimum(task, "s0", state)
    block = {"plugin": "gd", "sweep": sweep, "reference": "one_step"}
    plan = task.plan("s0", state, seed=2, planner=task.planner(block))
    assert plan.info["criteria"][0] == "ref"
    assert plan.value == pytest.approx(best, abs=1e-3)


def test_scoring_the_guess_by_the_evaluation_gives_every_ablation_the_same_start():
    """Full, Light, NoRef and Single differ in their criteria only: one pool, one score."""
    task = tddp.load_task(chain_task(seed=4, n_stages=5))
    state = np.full(task.graph.stages["s0"].dim, 0.3)
    ablations = [
        {},
        {"criteria": ["ref", "evaluation"]},
        {"references": False},
        {"criteria": ["evaluation"]},
    ]
    guesses = {}
    for scoring in ("evaluation", "first"):
        for i, ablation in enumerate(ablations):
            block = {"plugin": "gd", "init_scoring": scoring, **ablation}
            plan = task.plan("s0", state, seed=1, planner=task.planner(block))
            guesses[scoring, i] = plan.info["initial"]
            assert plan.info["candidates"] == 21  # 20 probe samples and one random fill
    for i in range(1, len(ablations)):
        np.testing.assert_array_equal(guesses["evaluation", i], guesses["evaluation", 0])
    # Scored by the first criterion, the reference conditions pick another candidate.
    assert guesses["first", 0] != guesses["first", 2]
