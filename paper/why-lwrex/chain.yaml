# The synthetic chain of chain_outliers.py (lwrex_chain.py has its true processes): a task on
# learned LWR models shaped like the pouring decomposition, as bench/plan.py's task_spec
# was at d77d435. chain.task(expectation) sets every model's expectation improvement.
name: pouring-like
stages:
  x0:
    state: {rx: [0, 1], ry: [0, 1]}
    action: {h: [0.0, 1.0]}
  x1:
    state: {rx: null, ry: null, h: null}
    action: {px: [-1.0, 1.0], pz: [0.0, 1.0]}
  x2:
    state: {dx: null, dy: null, v: null, ox: null, oz: null}
    reward: {plugin: quadratic, weight: {dx: 0.5, dy: 0.5}}
  x3:
    state: {fx: null, fy: null, w: null, z: null}
  x4:
    state: {amount: null, spill: null}
    reward: {plugin: linear, weight: {amount: 1.0, spill: 1.0}}
processes:
  - {from: [x0], to: x1, model: {plugin: lwr, expectation: true}}
  - {from: [x1], to: x2, model: {plugin: lwr, expectation: true}}
  - {from: [x2], to: x3, model: {plugin: lwr, expectation: true}}
  - {from: [x3], to: x4, model: {plugin: lwr, expectation: true}}
