# Fig. 8 (Sec. IV-B): on-line learning from scratch, 10 trials x 100 episodes.
name: fig8
description: Learning curves of on-line learning (sum vs UCB, gradient vs CMA-ES, exploration noise).
task: ../st5.yaml
kind: online
trials: 10
seed: 2015
online: {episodes: 100}
conditions:
  Sum/Grad:                                      # the task's own: sum of E[R], gd with noise
  Sum/Grad/NoNoise: {planner: {noise: false}}
  Sum/CMA: {planner: {plugin: cma}}
  Sum/iLQR: {planner: {plugin: ilqr}}                    # beyond the paper: Gauss-Newton steps, no noise
  UCB/Grad: {evaluation: {kind: ucb, f_ucb: 1.0}}
  # Beyond the paper: the default noise is ~0.2 % of the action ranges (docs/planning.md),
  # too small to change an outcome; 20× (~3.5 % of the range) tests exploration itself.
  Sum/Grad/Noise20: {planner: {noise_coefficient: 0.1}}
