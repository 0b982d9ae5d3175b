# The pouring task of Sec. IV with the paper's five-stage decomposition (Fig. 6, St5).
# x0 receiver position -a0 (grasp height)-> x1 -a1 (pouring position)-> x2 -> x3 -> x4,
# every process learned with LWR; rewards: receiver-movement penalty at x2, a_rcv − a_spill
# at x4. Stage and action names: tddp_pouring/stages.py.
name: pouring-st5
description: Pouring 100 bouncing spheres; St5 decomposition of Sec. IV-C.
# 100 balls in the receiver, none spilled, the receiver still: 0.0055 per ball.
best_reward: 0.55
reward_reference:   # printed under `tddp learn`'s table (docs/results.md)
  reachable: 0.35
  reachable_note: flow control stops pouring at 0.3 received
  learned: 0.063
  learned_failures: 0.49
  learned_note: "docs/results.md: Fig. 8 Sum/Grad, last 10 of 100 episodes, 10 trials, at 67201ef"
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
    state:   # bounds: arctan's range for the receiver's displacement (a push sends it
             # sliding, up to 2 m before x2); peak speed under the source's 0.6 m/s; the
             # pouring point minus the receiver over a1's bounds and a pushed receiver
      d_rcv_x: [-1.5708, 1.5708]
      d_rcv_y: [-1.5708, 1.5708]
      v_rcv: [0.0, 0.6]
      pour_x_rel: [-1.5, 0.7]
      pour_z_rel: [0.2, 1.0]
    reward:   # −(⟨Δx⟩² + ⟨Δy⟩² + ⟨v⟩²)
      plugin: quadratic
      weight: {d_rcv_x: 1.0, d_rcv_y: 1.0, v_rcv: 1.0}
    units: {d_rcv_x: rad, d_rcv_y: rad, v_rcv: rad, pour_x_rel: m, pour_z_rel: m}
  x3:
    state:   # flow centre minus receiver through arctan (the receiver may slide away),
             # flow variance (m^2, measured at most 0.16 over 60 episodes), pouring height
      flow_x_rel: [-1.5708, 1.5708]
      flow_y_rel: [-0.4, 0.4]
      flow_var: [0.0, 0.2]
      pour_z_rel: [0.2, 1.0]
    units: {flow_x_rel: rad, flow_y_rel: rad, flow_var: m², pour_z_rel: m}
  x4:
    state: {a_rcv: [0.0, 0.55], neg_a_spill: [-0.55, 0.0]}   # 0.0055 per ball, 100 balls
    reward: {plugin: linear, weight: {a_rcv: 1.0, neg_a_spill: 1.0}}   # a_rcv − a_spill
    units: {a_rcv: 0.0055/ball, neg_a_spill: 0.0055/ball}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
  - {from: [x2], to: x3, model: {plugin: lwr}}
  - {from: [x3], to: x4, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: gd, noise: true}
environment: {plugin: pouring, decomposition: st5, material: bouncy, receiver: default, scene: v2}
