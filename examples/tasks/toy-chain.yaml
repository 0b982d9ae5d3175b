# A three-stage chain: an action at `start`, a pass-through stage, a reward at `end`.
name: toy-chain
stages:
  start:
    state:  {p: [-1.0, 1.0]}            # name -> [low, high]; null = unbounded
    action: {u: [-0.5, 0.5]}
  middle:
    state:  {q: null}                    # no action: passed through
  end:
    state:  {r: null}
    reward: {plugin: quadratic, target: {r: 0.3}, weight: {r: 1.0}}
processes:
  - {from: [start], to: middle, model: {plugin: linear, A: [[1.0]], B: [[1.0]], noise: [[1.0e-3]]}}
  - {from: [middle], to: end, model: {plugin: linear, A: [[2.0]], c: [0.1], noise: [[1.0e-4]]}}
evaluation: {kind: sum}                  # or {kind: ucb, f_ucb: 1.0}
planner: {plugin: random}
environment:
  plugin: simulated
  truth:
    middle: {plugin: linear, A: [[1.0]], B: [[1.0]], noise: [[1.0e-3]]}
