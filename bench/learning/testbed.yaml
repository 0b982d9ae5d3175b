# The learning testbed (issue 28, item 4): a pouring-like chain x0 --move--> x1 --pour--> x2
# with a narrow reward peak at x2 and rare pushes in x1→x2. Dynamics, reward and the
# closed-form optimum: bench/learning/testbed.py (its plugins: --plugins that file).
# Models lwr and planner gd with their defaults: what a user gets from the plugin names.
name: learning-testbed
stages:
  x0:
    state: {s: [-0.2, 0.2]}
    action: {move: [-1.0, 1.0]}
  x1:
    state: {p: [-0.7, 0.7]}
    action: {pour: [-1.0, 1.0]}
  x2:
    state: {d: [-2.5, 2.5]}
    reward: {plugin: testbed-peak}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr}}
  - {from: [x1], to: x2, model: {plugin: lwr}}
planner: {plugin: gd}
environment: {plugin: testbed-chain, pushes: 0.07}
