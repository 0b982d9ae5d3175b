# Sample efficiency: tddp's on-line learning (gd, the task's own planner) against model-free
# CMA-ES on episode rewards (no model; docs/gymnasium.md), 10 trials x 100 episodes.
name: sample-efficiency
description: tddp (St5, gd) against model-free CMA-ES on episode rewards (open-loop and linear policy).
task: ../st5.yaml
kind: online
trials: 10
seed: 2015
online: {episodes: 100}
conditions:
  tddp/Grad:
  CMA/model-free: {planner: {plugin: episode_cma, policy: open_loop}}
  CMA/model-free/linear: {planner: {plugin: episode_cma, policy: linear}}
