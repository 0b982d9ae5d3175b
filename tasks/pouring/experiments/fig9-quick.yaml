# Quick Fig. 9/10: the three decompositions, 3 trials x 30 episodes.
name: fig9-quick
description: Quick version of Fig. 9 and 10 (3 trials x 30 episodes instead of 10 x 100).
task: ../st5.yaml
kind: online
trials: 3
seed: 2015
online: {episodes: 30}
conditions:
  St5/Sum/Grad:
  St4/Sum/Grad: {task: ../st4.yaml}
  St3/Sum/Grad: {task: ../st3.yaml}
plots:
  surface: {stage: x1, x: rcv_x, y: pour_x, conditions: [St5/Sum/Grad, St3/Sum/Grad], trials: [0, 1, 2]}
