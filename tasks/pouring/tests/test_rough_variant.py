"""The variant where the choice of skill matters: rough balls in a narrow-mouthed source."""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np
import pytest
import tddp
import yaml

from tddp_pouring import PouringEpisode, Skill, scene, stages

from .conftest import OVER

TASKS = Path(__file__).parents[1]
SHORT = Skill(pour_time_limit=2.0)  # a short flow control: the test checks the calls, not a pour


@pytest.fixture(scope="module")
def rough():
    return PouringEpisode(material="rough", source="narrow_mouth", record=False)


def test_the_variant_is_what_it_says():
    assert scene.SOURCES["narrow_mouth"].lip == 0.06
    assert scene.SOURCES["narrow_mouth"].opening == pytest.approx(0.18)
    assert scene.SOURCES["default"].lip == scene.LIP == 0.03
    assert scene.BALL_FRICTION == {"rough": 0.11}
    assert scene.restitution("rough") == pytest.approx(scene.restitution("less_bouncy"))
    # the other materials stay frictionless
    for material in ("bouncy", "less_bouncy"):
        assert 'condim="1" priority="1"' in scene.scene_xml(material)
        assert 'condim="3"' not in scene.scene_xml(material)


def test_rough_balls_have_friction_and_the_others_none(rough):
    """A ball sliding on the floor slows at mu g (g = 1 m/s^2); a frictionless one does not."""
    for episode, mu in ((rough, 0.11), (PouringEpisode(record=False), 0.0)):
        physics = episode.physics
        episode.reset(0)
        names = [physics.model.id2name(i, "geom") or "" for i in range(physics.model.ngeom)]
        ball = names.index("ball0")
        assert physics.model.geom_condim[ball] == (3 if mu else 1)
        q, v = physics._balls.start, physics._ball_dofs.start
        start = scene.ball_start_positions()[0]
        physics.data.qpos[q : q + 3] = np.array([-1.5, 0.0, scene.BALL_RADIUS]) - start
        physics.data.qvel[v : v + 3] = (0.5, 0.0, 0.0)
        for _ in range(int(0.2 / scene.TIMESTEP)):  # settle the contact
            physics.step()
        v0 = physics.data.qvel[v]
        seconds = 1.0
        for _ in range(int(seconds / scene.TIMESTEP)):
            physics.step()
        deceleration = (v0 - physics.data.qvel[v]) / seconds
        assert deceleration == pytest.approx(mu * 1.0, abs=0.01)
        episode.stage = None


def test_the_narrow_mouth_lips_reach_0_06_inwards(rough):
    """Each lip's inner face runs from a wall's inner top edge 0.06 m up and 0.06 m inwards,
    leaving a 0.18 m opening; balls under the lips still count as in the source."""
    rough.reset(0)
    physics, m = rough.physics, rough.physics.model
    t, w = scene.WALL, scene.SOURCE_WIDTH
    tips = []
    for name in ("px", "nx"):
        g = m.name2id(f"src_lip_{name}", "geom")
        size, rotation = m.geom_size[g], physics.data.geom_xmat[g].reshape(3, 3)
        along = rotation[:, 0] * size[0]
        face = physics.data.geom_xpos[g] - rotation[:, 2] * size[2]
        ends = physics.in_source_frame(np.array([face - along, face + along]))
        low, high = sorted(ends, key=lambda p: p[2])
        assert low[2] == pytest.approx(0.0, abs=1e-6)
        assert high[2] == pytest.approx(0.06, abs=1e-6)
        tips.append(high[0])
    assert abs(tips[0] - tips[1]) == pytest.approx(w - 2 * 0.06, abs=1e-6)
    under_lip = np.array([[-t - w / 2, 0.0, 0.05]])  # centre of the mouth, below the lips' top
    assert physics.inside_source(under_lip).all()
    assert not physics.inside_source(under_lip + [0.0, 0.0, 0.02]).any()
    rough.stage = None


def test_an_unknown_source_shape_is_refused():
    with pytest.raises(ValueError, match="unknown source shape 'bottle'; expected one of"):
        PouringEpisode(source="bottle")
    spec = tddp.load_task(TASKS / "st5-skills-rough.yaml").spec.model_dump(by_alias=True)
    spec["environment"]["source"] = "bottle"
    with pytest.raises(Exception, match="narrow_mouth"):
        tddp.load_task(spec).environment()


def test_the_skill_file_runs_a_short_episode_of_each_skill():
    task = tddp.load_task(TASKS / "st5-skills-rough.yaml")
    assert task.spec.environment["material"] == "rough"
    assert task.spec.environment["source"] == "narrow_mouth"
    env = task.environment()
    env.episode.skill = SHORT
    try:
        for skill in ("tip", "shake"):
            env.reset(0)
            env.step("x0", [OVER[0]])
            env.step("x1", list(OVER[1:]))
            env.select("x2", skill)
            params = stages.SKILL_ACTION_BOUNDS[skill].mean(axis=1)
            out = env.step(skill, params)
            assert set(out) == {f"{skill}_x3", f"{skill}_x4"}
            for stage, state in out.items():
                bounds = task.graph.stages[stage].context.state_bounds
                assert np.all((bounds[:, 0] <= state) & (state <= bounds[:, 1])), stage
            assert env.episode.result().tunnelled == 0
    finally:
        env.close()


def test_the_rough_skill_file_is_the_skill_graph_on_the_variant():
    """st5-skills-rough.yaml differs from st5-skills.yaml only in its name, description and
    the environment's material and source."""
    rough = yaml.safe_load((TASKS / "st5-skills-rough.yaml").read_text())
    plain = yaml.safe_load((TASKS / "st5-skills.yaml").read_text())
    assert rough["environment"] == plain["environment"] | {
        "material": "rough",
        "source": "narrow_mouth",
        "scene": "v1",  # scene v2 does not make this variant faster (tasks/pouring/README.md)
    }
    for key in ("name", "description", "environment"):
        rough.pop(key), plain.pop(key)
    assert rough == plain


def test_only_the_rough_material_uses_the_cg_solver():
    """The rough scenes choose CG; every other scene's XML is unchanged (no solver
    attribute, MuJoCo's default Newton)."""
    for material in scene.MATERIALS:
        for receiver in scene.RECEIVERS:
            for source in scene.SOURCES:
                xml = scene.scene_xml(material, receiver, source)
                if material == "rough":
                    assert ' solver="CG"' in xml
                else:
                    assert "solver=" not in xml
    assert PouringEpisode(record=False).physics.model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON


def test_cg_finds_the_contact_forces_newton_finds(rough):
    """From the settled pile in the narrow-mouthed source (122 contacts, 366 constraint rows),
    CG and Newton, both without warm start, give the same accelerations (to 1 % of g) and
    contact forces (to 0.1 % of the largest); CG cut short at 3 iterations does not."""
    rough.reset(0)
    model, data = rough.physics.model.ptr, rough.physics.data.ptr
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_CG

    def solve(solver, iterations=int(model.opt.iterations)):
        m = copy.deepcopy(model)
        m.opt.solver, m.opt.iterations = solver, iterations
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
        d = copy.deepcopy(data)
        mujoco.mj_forward(m, d)
        return d.qacc.copy(), d.efc_force[: d.nefc].copy()

    newton = solve(mujoco.mjtSolver.mjSOL_NEWTON)
    assert len(newton[1]) > 300
    for iterations, agrees in ((int(model.opt.iterations), True), (3, False)):
        qacc, force = solve(mujoco.mjtSolver.mjSOL_CG, iterations)
        gravity = abs(model.opt.gravity[2])
        close = (
            np.abs(qacc - newton[0]).max() <= 0.01 * gravity
            and np.abs(force - newton[1]).max() <= 1e-3 * np.abs(newton[1]).max()
        )
        assert close == agrees, iterations
    rough.stage = None
