# A tiny off-line experiment: models from 12 and 4 random episodes, 2 test episodes a trial.
name: tiny-offline
task: ../../data/learn-task.yaml
kind: offline
trials: 3
seed: 3
offline:
  model_sets: {Model-1: 12, Model-2: 4}
  test_episodes: 2
conditions:
  Random/64:
  Random/4: {planner: {samples: 4}}
  NoLWRex: {models: {lwr: {expectation: false}}}
