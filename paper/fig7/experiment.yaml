# Fig. 7 (Sec. IV-A): planning with models learned beforehand from random actions —
# Model-1 from 90 episodes, Model-2 from 30 — under the ablations of our DDP and CMA-ES.
# 20 trials, each with its own random model databases (its own random episodes), and
# 10 planned test episodes per trial and model set from random start states; trials are
# paired across conditions (same seed, same databases). comparison.csv holds mean ± SE,
# failure rates with Wilson intervals and paired differences from Grad/Full.
name: fig7
description: Dynamic programming comparison with well-learned (Model-1) and not well-learned (Model-2) models.
task: ../st5.yaml
kind: offline
trials: 20
seed: 2015
offline:
  model_sets: {Model-1: 90, Model-2: 30}
  test_episodes: 10
  shared_models: false           # each trial's own databases, learned once for all conditions
  train_references: true         # gd's references trained on each model set (docs/planning.md)
defaults:
  planner: {noise: false}        # planning quality: no exploration noise
conditions:
  Grad/Full:                                     # five criteria [ref, ref, J, J, J]
  Grad/Light: {planner: {criteria: [ref, evaluation]}}
  Grad/NoLWRex: {models: {lwr: {expectation: false}}}
  Grad/NoDBInit: {planner: {database_init: false}}
  Grad/NoRef: {planner: {references: false}}
  Grad/Single: {planner: {criteria: [evaluation]}}
  CMA/DBInit: {planner: {plugin: cma, database_init: true}}
  CMA/NoDBInit: {planner: {plugin: cma, database_init: false}}
  iLQR/DBInit: {planner: {plugin: ilqr, database_init: true}}  # beyond the paper: Gauss-Newton steps
  Grad/Full/OneStep: {planner: {reference: one_step}}          # the paper's one-step ref criterion
  Grad/Full/SameGuess: {planner: {init_scoring: evaluation}}   # NoRef's guess: criteria compared alone
plots:   # Fig. 10-style view of the planned J at x1 from Model-1, with and without LWRex
  surface: {stage: x1, x: rcv_x, y: pour_x, conditions: [Grad/Full, Grad/NoLWRex]}
