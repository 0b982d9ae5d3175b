# Quick Fig. 8: the same conditions, 2 trials x 30 episodes (the early phase of learning,
# where the paper sees Sum/Grad/NoNoise ahead of Sum/CMA).
name: fig8-quick
description: Quick version of Fig. 8 (2 trials x 30 episodes instead of 10 x 100).
task: ../st5.yaml
kind: online
trials: 2
seed: 2015
online: {episodes: 30}
conditions:
  Sum/Grad:
  Sum/Grad/NoNoise: {planner: {noise: false}}
  Sum/CMA: {planner: {plugin: cma}}
  Sum/iLQR: {planner: {plugin: ilqr}}
  UCB/Grad: {evaluation: {kind: ucb, f_ucb: 1.0}}
