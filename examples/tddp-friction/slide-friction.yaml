# The slide task of tutorial 1 with known physics: the `friction` model of the
# tddp-friction package predicts where the puck stops; nothing needs learning, so the
# first plan is already good.
name: slide-friction
stages:
  start:
    state:  {x: [0.0, 1.0]}
    action: {push: [0.0, 3.0]}
  moving:
    state:  {x: null, v: null}
  stopped:
    state:  {x: null}
    reward: {plugin: quadratic, target: {x: 1.5}}
processes:
  - from: [start]
    to: moving
    model: {plugin: linear, A: [[1.0], [0.0]], B: [[0.0], [1.0]], noise: [1.0e-6, 1.0e-6]}
  - from: [moving]
    to: stopped
    model: {plugin: friction, mu: 0.3}          # from the installed package
planner: {plugin: gd}
environment:
  plugin: simulated
  truth:
    stopped: {plugin: friction, mu: 0.32, noise: 1.0e-4}   # the real track is a bit rougher
