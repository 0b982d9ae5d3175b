# St4 of Sec. IV-C: x3 is replaced by (a_rcv4 − a_spill4), the final reward, and x4 is removed.
name: pouring-st4
description: Pouring 100 bouncing spheres; St4 decomposition of Sec. IV-C.
stages:
  x0:
    state: {rcv_x: [0.5, 0.8], rcv_y: [-0.1, 0.1]}
    action: {h_g: [0.05, 0.45]}
  x1:
    state: {rcv_x: [0.5, 0.8], rcv_y: [-0.1, 0.1], h_g: [0.05, 0.45]}
    action: {pour_x_rel: [-0.55, 0.35], pour_z: [0.25, 0.8]}
  x2:
    state: {d_rcv_x: null, d_rcv_y: null, v_rcv: null, pour_x_rel: null, pour_z_rel: null}
    reward:
      plugin: quadratic
      weight: {d_rcv_x: 1.0, d_rcv_y: 1.0, v_rcv: 1.0}
  x3:
    state: {amount: null}
    reward: {plugin: linear, weight: {amount: 1.0}}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
  - {from: [x2], to: x3, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: gd, noise: true}
environment: {plugin: pouring, decomposition: st4, material: bouncy, receiver: default}
