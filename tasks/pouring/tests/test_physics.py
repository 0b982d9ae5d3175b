"""Physics sanity of the scene: pouring outcomes, pushing, containment, restitution, walls."""

from __future__ import annotations

import numpy as np
import pytest

from tddp_pouring import AMOUNT_PER_BALL, PouringEpisode, scene
from tddp_pouring.physics import SRC


def test_pouring_low_over_the_receiver_fills_it(low_over):
    assert low_over.counts["rcv"] >= 50, low_over.counts
    assert low_over.observations["x4"][0] == pytest.approx(low_over.counts["rcv"] * AMOUNT_PER_BALL)


def test_pouring_far_beside_the_receiver_spills(beside):
    assert beside.counts["rcv"] <= 3, beside.counts
    assert beside.counts["spill"] >= 30, beside.counts
    assert beside.observations["x4"][1] <= -30 * AMOUNT_PER_BALL


def test_low_grasp_close_to_the_receiver_pushes_it(push, low_over):
    d_x, d_y, v = push.observations["x2"][:3]
    assert abs(d_x) + abs(d_y) > 0.02, push.observations["x2"]
    assert v > 0.05, push.observations["x2"]
    # a high grasp at the same height leaves the receiver where it was
    assert np.all(np.abs(low_over.observations["x2"][:3]) < 1e-3), low_over.observations["x2"]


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


def test_no_ball_leaves_the_source_before_flow_control(low_over, beside, push):
    for result in (low_over, beside, push):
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


def test_no_ball_passes_through_a_wall(low_over, beside, push):
    for result in (low_over, beside, push):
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
