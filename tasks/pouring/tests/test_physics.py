"""Physics sanity of the scene: pouring outcomes, flow control, the sliding receiver, the
mouth lips, the read-outs, containment, restitution, walls."""

from __future__ import annotations

import numpy as np
import pytest

from tddp_pouring import AMOUNT_PER_BALL, PouringEpisode, scene, simulate_pour
from tddp_pouring.physics import SRC
from tddp_pouring.task import PouringTask

from .conftest import OVER


def test_flow_control_stops_close_to_the_target(over):
    # Measured over 30 episodes in the README; here one pour over the receiver: flow control
    # stops at 0.3 and the balls still in flight add a few (without the lips and at the
    # per-tick tipping rate this episode ended at 0.48).
    assert over.end_reason == "poured", over.counts
    assert 0.3 <= over.observations["x4"][0] <= 0.37, over.counts
    assert over.observations["x4"][0] == pytest.approx(over.counts["rcv"] * AMOUNT_PER_BALL)


def test_pour_x_is_absolute_so_the_best_one_depends_on_the_receiver(episode, over):
    # the same world pour_x over a receiver 0.17 m further away (seed 4, base at 0.887 m)
    # misses it, although it fills seed 0's receiver
    far = simulate_pour(4, *OVER, episode=episode)
    assert far.observations["x1"][0] > over.observations["x1"][0] + 0.15
    assert far.counts["rcv"] <= 5 < far.counts["spill"], far.counts


def test_pouring_far_beside_the_receiver_spills(beside):
    assert beside.end_reason == "spilled"
    assert beside.counts["rcv"] <= 3, beside.counts
    assert beside.counts["spill"] >= 5, beside.counts
    assert beside.observations["x4"][1] <= -5 * AMOUNT_PER_BALL


def test_low_grasp_close_to_the_receiver_pushes_it_and_it_keeps_sliding(episode, push, over):
    d_x, d_y, v = push.observations["x2"][:3]
    assert abs(d_x) + abs(d_y) > 0.02, push.observations["x2"]
    assert v > 0.05, push.observations["x2"]
    # on the near-frictionless floor it slides on after x2: at the end it is much further
    rcv = episode.physics._rcv_qpos
    start = push.observations["x1"][:2]
    at_x2 = push.qpos[push.phases["flow_control"] - 1, rcv : rcv + 2]
    at_end = push.qpos[-1, rcv : rcv + 2]
    assert at_x2 - start == pytest.approx([push.raw["d_rcv_x"], push.raw["d_rcv_y"]], abs=1e-12)
    assert np.hypot(*(at_end - start)) > 3 * np.hypot(*(at_x2 - start))
    # a grasp above the receiver's rim leaves it where it was until x2
    assert np.all(np.abs(over.observations["x2"][:3]) < 1e-3), over.observations["x2"]


def test_a_shoved_receiver_slides_as_on_the_ode_floor():
    """A 0.1 m/s shove: at friction 0.001 and g = 1 it loses 0.001 m/s per second, so it
    slides 0.198 m in 2 s (at the former friction 0.3 it stopped after 1.7 cm)."""
    episode = PouringEpisode(record=False)
    episode.reset(1)
    physics = episode.physics
    start = physics.receiver_position()
    physics.data.qvel[physics._rcv_dof] = 0.1
    physics.step(int(round(2.0 / scene.TIMESTEP)))
    moved = physics.receiver_position() - start
    assert moved[0] == pytest.approx(0.1 * 2.0 - 0.5 * scene.FRICTION * 1.0 * 2.0**2, abs=0.004)
    assert abs(moved[1]) < 1e-3 and abs(moved[2]) < 1e-3  # neither turned aside nor lifted
    # mass: the ODE receiver's ratio to a ball (plates of density 100, balls 1)
    mass = physics.model.body_mass[physics._rcv_body]
    assert mass / scene.BALL_MASS == pytest.approx(3056, rel=0.01)


def test_the_four_mouth_lips_lean_inwards_at_45_degrees(episode):
    """Each lip's inner face runs from a wall's inner top edge 0.03 m up and 0.03 m inwards."""
    episode.reset(0)
    physics, m = episode.physics, episode.physics.model
    t, w, d = scene.WALL, scene.SOURCE_WIDTH, scene.SOURCE_DEPTH
    centre = np.array([-t - w / 2, 0.0])  # inner centre (x, y) in the source frame
    for name, axis in (("px", 0), ("nx", 0), ("py", 1), ("ny", 1)):
        g = m.name2id(f"src_lip_{name}", "geom")
        size, rotation = m.geom_size[g], physics.data.geom_xmat[g].reshape(3, 3)
        along = rotation[:, axis] * size[axis]
        face = physics.data.geom_xpos[g] - rotation[:, 2] * size[2]  # the inner face's centre
        # (geom poses lag qpos by one substep: tolerance 1e-6 m)
        ends = physics.in_source_frame(np.array([face - along, face + along]))
        low, high = sorted(ends, key=lambda p: p[2])
        half_inner = (w if axis == 0 else d) / 2
        assert low[2] == pytest.approx(0.0, abs=1e-6)  # at the walls' top
        assert abs(low[axis] - centre[axis]) == pytest.approx(half_inner, abs=1e-6)
        assert high[2] - low[2] == pytest.approx(scene.LIP, abs=1e-6)
        assert abs(high[axis] - centre[axis]) == pytest.approx(half_inner - scene.LIP, abs=1e-6)
    episode.stage = None


def test_x2_is_read_after_the_pouring_servo_settled(episode, over):
    sk, physics = episode.skill, episode.physics
    i = over.phases["flow_control"] - 1  # the tick x2 was read after
    z, prev = (over.qpos[k, physics._slide_z] for k in (i, i - 1))
    assert abs(z - prev) / scene.CONTROL_TIMESTEP <= sk.settle_speed
    rcv_z = over.qpos[i, physics._rcv_qpos + 2]
    assert over.observations["x2"][4] == pytest.approx(scene.PIVOT_START[1] + z - rcv_z, abs=1e-9)
    # the servo had time to settle: x2 is not read while the shift is still moving
    assert over.phases["flow_control"] > over.phases["settle_pour"]


def test_the_flow_filter_starts_at_the_first_flow_balls():
    task = PouringTask((0.5, 0.9), (-0.1, 0.1))
    task.seed(0)
    task.start_flow_filter()
    assert task.flow_position is None
    first = np.array([[0.6, 0.02], [0.64, -0.02]])
    task._filter_flow(first)
    assert task.flow_position == pytest.approx([0.62, 0.0])  # not the pouring point
    assert task.flow_variance == pytest.approx(0.02**2 + 0.02**2)
    task._filter_flow(np.array([[0.72, 0.0]]))
    pool = np.array([0.6, 0.64, 0.72]).mean()
    gain = 0.5 / (0.1 * 2 + 1.0)  # sm1's gain at the second observation
    assert task.flow_position[0] == pytest.approx(0.62 + gain * (pool - 0.62))
    assert task.flow_variance >= 0.02**2 + 0.02**2  # sm1 keeps the running maximum


def test_a_filled_pour_observes_the_flow_inside_the_receiver(over):
    # x3's flow centre relative to the receiver: inside its inner half-width (0.15 m)
    assert abs(over.raw["flow_x_rel"]) < 0.15, over.raw
    assert abs(over.raw["flow_y_rel"]) < 0.2, over.raw


def test_balls_stay_in_the_upright_source(episode):
    episode.reset(5)
    assert episode.task.counts()["src"] == scene.N_BALLS
    # carry the upright source 0.3 m sideways and up over 3 s, then hold it for 2 s
    start = np.array([scene.PIVOT_START[0], scene.PIVOT_START[1], 0.0])
    goal = start + (0.3, 0.1, 0.0)
    for i in range(1, 201):
        episode.env.step(start + min(1.0, i / 120) * (goal - start))
        assert episode.task.counts()["src"] == scene.N_BALLS
    episode.stage = None


def test_no_ball_leaves_the_source_before_flow_control(over, beside, push):
    for result in (over, beside, push):
        before = result.classes[: result.phases["shift"]]
        assert np.all(before == SRC)


def _drop_restitution(material: str) -> float:
    """Drop one ball from 0.3 m onto the floor; e = rebound speed / impact speed."""
    episode = PouringEpisode(material=material, record=False)
    episode.reset(0)
    physics = episode.physics
    q = physics._balls.start  # the first ball's x, y, z slide joints
    start = scene.ball_start_positions()[0]
    physics.data.qpos[q : q + 3] = np.array([-1.0, 0.0, 0.3]) - start
    physics.data.qvel[physics._ball_dofs.start : physics._ball_dofs.start + 3] = 0.0
    dof = physics._ball_dofs.start + 2
    vz = []
    for _ in range(int(1.6 / scene.TIMESTEP)):
        physics.step()
        vz.append(physics.data.qvel[dof])
    vz = np.array(vz)
    first_up = int(np.argmax(vz > 0))
    assert first_up > 0, "the ball never bounced"
    impact = -vz[:first_up].min()
    rebound = vz[first_up:].max()
    assert impact == pytest.approx(np.sqrt(2 * 1.0 * (0.3 - scene.BALL_RADIUS)), rel=0.05)
    return float(rebound / impact)


def test_restitution_by_drop_test():
    bouncy = _drop_restitution("bouncy")
    assert bouncy >= 0.6
    assert bouncy == pytest.approx(scene.restitution("bouncy"), abs=0.05)
    less = _drop_restitution("less_bouncy")
    assert less == pytest.approx(scene.restitution("less_bouncy"), abs=0.08)
    assert less < bouncy - 0.2


def test_no_ball_passes_through_a_wall(over, beside, push):
    for result in (over, beside, push):
        assert result.tunnelled == 0
        # none fell through the floor
        assert np.all(result.positions[:, :, 2] > 0.5 * scene.BALL_RADIUS)


def test_the_wall_check_detects_a_ball_shot_through_a_wall(episode):
    # A ball at 8 m/s tunnels through the 2 cm wall at this contact stiffness; the
    # per-tick check must notice (so a zero count above means something).
    episode.reset(0)
    physics = episode.physics
    ball = int(np.argmax(physics.ball_positions()[:, 0]))  # next to the mouth-side wall
    dof = physics._ball_dofs.start + 3 * ball
    physics.data.qvel[dof] = 8.0
    for _ in range(4):
        episode.env.step(np.array([scene.PIVOT_START[0], scene.PIVOT_START[1], 0.0]))
    episode.stage = None
    assert episode.task.tunnelled >= 1


# --- scene versions (v1, the old scene; v2, the faster one) ------------------------------
def test_scene_v2_keeps_the_restitution_at_its_longer_timestep():
    """The balls' solref is scaled with the timestep: a drop test gives v1's restitution."""
    for material in ("bouncy", "less_bouncy"):
        drops = []
        for name in ("v1", "v2"):
            version = scene.SCENES[name]
            k, b = scene.ball_solref(material, version)
            assert np.sqrt(-k) * version.timestep == pytest.approx(0.5)
            drops.append(_ball_drop(k, b, version.timestep))
        assert drops[1] == pytest.approx(drops[0], abs=0.02), (material, drops)


def _ball_drop(k: float, b: float, dt: float) -> float:
    import mujoco

    xml = f"""<mujoco><option timestep="{dt}" gravity="0 0 -1" integrator="implicitfast"/>
      <worldbody><geom type="plane" size="1 1 .1"/><body pos="0 0 0.5">
      <joint type="slide" axis="0 0 1"/><geom type="sphere" size="0.025" mass="0.005"
      condim="1" priority="1" solref="{k} {b}" solimp="0.9 0.95 0.001"/></body></worldbody>
      </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    touching, v_in = False, None
    for _ in range(int(3 / dt)):
        v = float(data.qvel[0])
        mujoco.mj_step(model, data)
        if data.ncon and not touching:
            v_in = v
        if touching and not data.ncon:
            return -float(data.qvel[0]) / v_in
        touching = data.ncon > 0
    raise AssertionError("the ball did not bounce")


def test_scene_v2_starts_from_the_settled_pile_with_the_seeds_receiver():
    old, new = PouringEpisode(record=False), PouringEpisode(record=False, version="v2")
    for seed in (0, 3):
        x0_old, x0_new = old.reset(seed)["x0"], new.reset(seed)["x0"]
        # the receiver where v1's settling leaves it, to well under a millimetre
        assert np.allclose(x0_new, x0_old, atol=1e-4), (seed, x0_old, x0_new)
        assert new.physics.data.time == pytest.approx(new.skill.settle_start)
        # the pile at rest in the upright source, every ball classed src
        assert np.all(new.task.classes == SRC)
        inside = new.physics.inside_source(
            new.physics.in_source_frame(new.physics.ball_positions())
        )
        assert inside.all()
    with pytest.raises(ValueError, match="unknown scene version 'v3'"):
        PouringEpisode(version="v3")


def test_the_at_rest_rule_needs_every_ball_still_and_in_a_container_or_spilled():
    from tddp_pouring.flow_control import REST_SPEED
    from tddp_pouring.physics import BOUNCE, SPILL

    episode = PouringEpisode(record=False, version="v2")
    episode.reset(0)
    physics = episode.physics
    physics.data.qvel[:] = 0.0  # the settled pile, stopped
    physics.forward()
    assert episode.at_rest()
    ball = physics._ball_dofs.start
    physics.data.qvel[ball + 2] = 2 * REST_SPEED  # one ball moving
    assert not episode.at_rest()
    episode.task.classes[0] = SPILL  # ... but spilled: its motion changes no count
    assert episode.at_rest()
    episode.task.classes[1] = BOUNCE  # a ball outside both containers, not spilled
    assert not episode.at_rest()
    episode.task.classes[1] = SRC
    physics.data.qvel[physics._rcv_dof] = 2 * REST_SPEED  # the receiver sliding
    assert not episode.at_rest()
    physics.data.qvel[physics._rcv_dof] = 0.0
    physics.data.qvel[physics._tip_dof] = 2 * REST_SPEED  # the source turning
    assert not episode.at_rest()
