# St3 of Sec. IV-C: x2 is replaced by the total reward a_rcv − a_spill − (⟨Δx⟩² + ⟨Δy⟩² + ⟨v⟩²);
# x3 and x4 are removed.
name: pouring-st3
description: Pouring 100 bouncing spheres; St3 decomposition of Sec. IV-C.
# 100 balls in the receiver, none spilled, the receiver still: 0.0055 per ball.
best_reward: 0.55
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
    state: {total: [-7.96, 0.55]}   # a_rcv − a_spill ∈ [−0.55, 0.55] minus 3 arctan² terms
    reward: {plugin: linear, weight: {total: 1.0}}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: gd, noise: true}
environment: {plugin: pouring, decomposition: st3, material: bouncy, receiver: default, scene: v2}
