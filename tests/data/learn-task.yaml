# A small analytic task learned with LWR: an action at `start`, an action-less `middle`.
name: learn-lwr
stages:
  start:
    state: {p: [-1.0, 1.0]}
    action: {u: [-1.0, 1.0]}
  middle:
    state: {q: null}
  end:
    state: {r: null}
    reward: {plugin: quadratic, target: {r: 0.5}, weight: {r: 1.0}}
processes:
  - {from: [start], to: middle, model: {plugin: lwr}}
  - {from: [middle], to: end, model: {plugin: lwr}}
evaluation: {kind: sum}
planner: {plugin: random, samples: 64}
environment:
  plugin: simulated
  truth:
    middle: {plugin: linear, A: [[0.6]], B: [[0.8]], noise: 1.0e-4}
    end: {plugin: linear, A: [[1.5]], c: [-0.2], noise: 1.0e-4}
