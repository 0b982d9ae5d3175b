name: two-skills
description: >
  Reach y = 0.5 by tipping or y = -0.5 by shaking, from x. Tipping moves y by at most 0.3;
  shaking starts a flow with a probability that grows with the shaking speed.
stages:
  start:
    state: {x: [-1.0, 1.0]}
    select: [tip, shake]                  # the skill: one of the two successors
  tip:
    state: {x: null}
    action: {angle: [-0.3, 0.3]}
  tipped:
    state: {y: null}
    reward: {plugin: quadratic, target: {y: 0.5}}
  shake:
    state: {x: null}
    action: {speed: [0.0, 1.0]}
    bifurcation:                          # flow started or not
      branches: [flowing, stuck]
      # p_flowing = 0.4 + 0.6 speed, p_stuck = 0.6 - 0.6 speed
      model: {plugin: linear, A: [[0.0], [0.0]], B: [[0.6], [-0.6]], c: [0.4, 0.6]}
  flowing:
    state: {y: null}
    reward: {plugin: quadratic, target: {y: -0.5}}
  stuck:
    state: {y: null}
    reward: {plugin: quadratic, target: {y: -0.5}}
processes:
  - {from: [start], to: tip, model: {plugin: linear, A: [[1.0]]}}
  - {from: [start], to: shake, model: {plugin: linear, A: [[1.0]]}}
  - {from: [tip], to: tipped, model: {plugin: linear, A: [[1.0]], B: [[1.0]]}}
  - {from: [shake], to: flowing, model: {plugin: linear, A: [[1.0]], B: [[0.4]], c: [-0.6]}}
  - {from: [shake], to: stuck, model: {plugin: linear, A: [[1.0]], B: [[0.0]]}}
