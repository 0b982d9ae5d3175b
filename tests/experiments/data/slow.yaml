# Six trials of 4 episodes, each step sleeping 0.15 s: slow enough to interrupt midway.
name: slow-online
task: ../../data/learn-task.yaml
kind: online
trials: 3
seed: 11
online: {episodes: 4}
defaults:
  environment:   # another plugin: the whole block is replaced
    plugin: slow-simulated
    delay: 0.15
    truth:
      middle: {plugin: linear, A: [[0.6]], B: [[0.8]], noise: 1.0e-4}
      end: {plugin: linear, A: [[1.5]], c: [-0.2], noise: 1.0e-4}
conditions:
  A:
  B: {planner: {samples: 8}}
