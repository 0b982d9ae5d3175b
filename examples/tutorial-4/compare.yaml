# The zoom planner of zoom.py against gd (stochastic DDP) and cma (CMA-ES), learning
# the slide task of tutorial 1 from scratch: 3 conditions x 3 trials x 20 episodes.
name: compare-planners
description: zoom vs gd vs cma on the slide task, on-line.
task: ../tutorial-1/slide.yaml
kind: online
trials: 3
seed: 0
online: {episodes: 20}
conditions:
  gd:                                   # the task's own planner
  cma: {planner: {plugin: cma, budget: 100}}
  zoom: {planner: {plugin: zoom, points: 9}}
executor: {plugin: local, workers: 0}   # in this process; 2 for two worker processes
plots: {window: 5}
