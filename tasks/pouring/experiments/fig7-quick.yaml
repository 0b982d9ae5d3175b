# Quick Fig. 7: the same model sets (90 and 30 random episodes) and conditions, 4 trials.
name: fig7-quick
description: Quick version of Fig. 7 (4 trials instead of 20).
task: ../st5.yaml
kind: offline
trials: 4
seed: 2015
offline:
  model_sets: {Model-1: 90, Model-2: 30}
  test_episodes: 1
defaults:
  planner: {noise: false}
conditions:
  Grad/Full:
  Grad/Light: {planner: {criteria: [ref, evaluation]}}
  Grad/NoLWRex: {models: {lwr: {expectation: false}}}
  Grad/NoDBInit: {planner: {database_init: false}}
  Grad/NoRef: {planner: {references: false}}
  Grad/Single: {planner: {criteria: [evaluation]}}
  CMA/DBInit: {planner: {plugin: cma, database_init: true}}
  CMA/NoDBInit: {planner: {plugin: cma, database_init: false}}
  iLQR/DBInit: {planner: {plugin: ilqr, database_init: true}}
plots:   # Fig. 10-style view of the planned J at x1 from Model-1, with and without LWRex
  surface: {stage: x1, x: rcv_x, y: pour_x, conditions: [Grad/Full, Grad/NoLWRex]}
