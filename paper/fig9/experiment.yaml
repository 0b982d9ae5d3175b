# Fig. 9 and 10 (Sec. IV-C): on-line learning with three decompositions, 10 x 100 episodes;
# Fig. 10 draws the estimated J at x1 over RCV x and POUR x from St5's and St3's models.
name: fig9
description: Learning curves in different decompositions (St5, St4, St3).
task: ../st5.yaml
kind: online
trials: 10
seed: 2015
online: {episodes: 100}
conditions:
  St5/Sum/Grad:
  St4/Sum/Grad: {task: ../st4.yaml}
  St3/Sum/Grad: {task: ../st3.yaml}
plots:
  surface: {stage: x1, x: rcv_x, y: pour_x, conditions: [St5/Sum/Grad, St3/Sum/Grad]}
