# The skill graph of st5-skills.yaml on a variant of the task where the choice of skill
# matters: rough balls (restitution 0.30, sliding friction 0.11, no rolling) in a source
# with a funnel neck (lips of 0.06 m, a 0.18 m opening). Tipped, the rough balls tend to
# stall in the neck; shaking keeps them moving. Measured shares of start states where each
# skill is the better one: tasks/pouring/README.md ("A variant where the choice matters").
# Stage and action names: tddp_pouring/stages.py.
name: pouring-st5-skills-rough
description: Pouring 100 rough spheres through a narrow mouth by tipping or by shaking (St5 with two skills).
stages:
  x0:
    state: {rcv_x: [0.5, 0.9], rcv_y: [-0.1, 0.1]}
    action: {h_g: [0.05, 0.45]}
    units: {rcv_x: m, rcv_y: m, h_g: m}
  x1:
    state: {rcv_x: [0.5, 0.9], rcv_y: [-0.1, 0.1], h_g: [0.05, 0.45]}
    action: {pour_x: [0.2, 1.2], pour_z: [0.25, 0.8]}   # world coordinates (m)
    units: {rcv_x: m, rcv_y: m, h_g: m, pour_x: m, pour_z: m}
  x2:
    state: &x2   # bounds as st5.yaml's x2
      d_rcv_x: [-1.5708, 1.5708]
      d_rcv_y: [-1.5708, 1.5708]
      v_rcv: [0.0, 0.6]
      pour_x_rel: [-1.5, 0.7]
      pour_z_rel: [0.2, 1.0]
    reward:   # −(⟨Δx⟩² + ⟨Δy⟩² + ⟨v⟩²)
      plugin: quadratic
      weight: {d_rcv_x: 1.0, d_rcv_y: 1.0, v_rcv: 1.0}
    select: [tip, shake]
    units: {d_rcv_x: rad, d_rcv_y: rad, v_rcv: rad, pour_x_rel: m, pour_z_rel: m}
  tip:
    state: *x2
    action: {dtheta1: [0.01, 0.02], dtheta2: [0.002, 0.005]}   # rad per tick
    units: {d_rcv_x: rad, d_rcv_y: rad, v_rcv: rad, pour_x_rel: m, pour_z_rel: m, dtheta1: rad/tick, dtheta2: rad/tick}
  tip_x3:
    state: &x3   # bounds as st5.yaml's x3
      flow_x_rel: [-1.5708, 1.5708]
      flow_y_rel: [-0.4, 0.4]
      flow_var: [0.0, 0.2]
      pour_z_rel: [0.2, 1.0]
    units: {flow_x_rel: rad, flow_y_rel: rad, flow_var: m², pour_z_rel: m}
  tip_x4:
    state: &x4 {a_rcv: [0.0, 0.55], neg_a_spill: [-0.55, 0.0]}
    reward: &amount {plugin: linear, weight: {a_rcv: 1.0, neg_a_spill: 1.0}}
    units: {a_rcv: 0.0055/ball, neg_a_spill: 0.0055/ball}
  shake:
    state: *x2
    # m/s; amplitude (m) and direction (rad from vertical) of the shaking axis
    action: {shake_speed: [0.7, 0.9], shake_amp: [0.05, 0.1], shake_angle: [-1.5708, 1.5708]}
    units: {d_rcv_x: rad, d_rcv_y: rad, v_rcv: rad, pour_x_rel: m, pour_z_rel: m, shake_speed: m/s, shake_amp: m, shake_angle: rad}
  shake_x3:
    state: *x3
    units: {flow_x_rel: rad, flow_y_rel: rad, flow_var: m², pour_z_rel: m}
  shake_x4:
    state: *x4
    reward: *amount
    units: {a_rcv: 0.0055/ball, neg_a_spill: 0.0055/ball}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
  - &identity
    from: [x2]
    to: tip
    model:
      plugin: linear
      A: [[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]]
  - {<<: *identity, to: shake}
  - {from: [tip], to: tip_x3, model: {plugin: lwr}}
  - {from: [tip_x3], to: tip_x4, model: {plugin: lwr}}
  - {from: [shake], to: shake_x3, model: {plugin: lwr}}
  - {from: [shake_x3], to: shake_x4, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: gd, noise: true}
environment:
  {plugin: pouring, decomposition: skills, material: rough, receiver: default, source: narrow_mouth,
   scene: v1}   # v2 is no faster on this material (README, Scene versions)
