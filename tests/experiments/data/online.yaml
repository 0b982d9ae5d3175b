# A tiny on-line experiment on an analytic LWR task: 2 conditions x 2 trials x 6 episodes.
name: tiny-online
task: ../../data/learn-task.yaml
kind: online
trials: 2
seed: 7
online: {episodes: 6}
conditions:
  Random/64:
  Random/8:
    planner: {samples: 8}
  Linear:
    override:
      processes:
        - {from: [start], to: middle, model: {plugin: lwr}}
        - {from: [middle], to: end, model: {plugin: linear, A: [[1.5]], c: [-0.2], noise: [[1.0e-4]]}}
plots:
  surface: {stage: start, x: p, y: u, grid: 9}
