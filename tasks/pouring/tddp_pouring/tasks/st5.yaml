# The pouring task of Sec. IV with the paper's five-stage decomposition (Fig. 6, St5).
# x0 receiver position -a0 (grasp height)-> x1 -a1 (pouring position)-> x2 -> x3 -> x4,
# every process learned with LWR; rewards: receiver-movement penalty at x2, a_rcv − a_spill
# at x4. Stage and action names: tddp_pouring/stages.py.
name: pouring-st5
description: Pouring 100 bouncing spheres; St5 decomposition of Sec. IV-C.
stages:
  x0:
    state: {rcv_x: [0.5, 0.8], rcv_y: [-0.1, 0.1]}
    action: {h_g: [0.05, 0.45]}
  x1:
    state: {rcv_x: [0.5, 0.8], rcv_y: [-0.1, 0.1], h_g: [0.05, 0.45]}
    action: {pour_x_rel: [-0.55, 0.35], pour_z: [0.25, 0.8]}
  x2:
    state: {d_rcv_x: null, d_rcv_y: null, v_rcv: null, pour_x_rel: null, pour_z_rel: null}
    reward:   # −(⟨Δx⟩² + ⟨Δy⟩² + ⟨v⟩²)
      plugin: quadratic
      weight: {d_rcv_x: 1.0, d_rcv_y: 1.0, v_rcv: 1.0}
  x3:
    state: {flow_x_rel: null, flow_y_rel: null, flow_var: null, pour_z_rel: null}
  x4:
    state: {a_rcv: null, neg_a_spill: null}
    reward: {plugin: linear, weight: {a_rcv: 1.0, neg_a_spill: 1.0}}   # a_rcv − a_spill
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
  - {from: [x2], to: x3, model: {plugin: lwr}}
  - {from: [x3], to: x4, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: gd, noise: true}
environment: {plugin: pouring, decomposition: st5, material: bouncy, receiver: default}
