# St4 of Sec. IV-C: x3 is replaced by (a_rcv4 − a_spill4), the final reward, and x4 is removed.
name: pouring-st4
description: Pouring 100 bouncing spheres; St4 decomposition of Sec. IV-C.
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
    state:   # bounds: arctan's range for the receiver's displacement (a push sends it
             # sliding, up to 2 m before x2); peak speed under the source's 0.6 m/s; the
             # pouring point minus the receiver over a1's bounds and a pushed receiver
      d_rcv_x: [-1.5708, 1.5708]
      d_rcv_y: [-1.5708, 1.5708]
      v_rcv: [0.0, 0.6]
      pour_x_rel: [-1.5, 0.7]
      pour_z_rel: [0.2, 1.0]
    reward:
      plugin: quadratic
      weight: {d_rcv_x: 1.0, d_rcv_y: 1.0, v_rcv: 1.0}
    units: {d_rcv_x: rad, d_rcv_y: rad, v_rcv: rad, pour_x_rel: m, pour_z_rel: m}
  x3:
    state: {amount: [-0.55, 0.55]}   # a_rcv − a_spill, 0.0055 per ball, 100 balls
    reward: {plugin: linear, weight: {amount: 1.0}}
    units: {amount: 0.0055/ball}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
  - {from: [x2], to: x3, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: gd, noise: true}
environment: {plugin: pouring, decomposition: st4, material: bouncy, receiver: default, scene: v2}
