# Fig. 8's on-line setup (Sec. IV-B: St5, sum of E[R], gradient planner with exploration
# noise, learning from scratch) run for 10 trials x 300 episodes, where the data grow, with
# the processes learned by LWR (the task's own models) or by stochastic neural networks
# (the nn plugin, tddp[nn]).
name: fig8-nn-long
description: Longer on-line learning of St5 (300 episodes) with lwr vs nn process models.
task: ../st5.yaml
kind: online
trials: 10
seed: 2015
online: {episodes: 300}
conditions:
  LWR:                                   # the task's own: every process {plugin: lwr}
  NN:
    override:
      processes:
        - {from: [x0], to: x1, model: {plugin: nn}}
        - {from: [x1], to: x2, model: {plugin: nn}}
        - {from: [x2], to: x3, model: {plugin: nn}}
        - {from: [x3], to: x4, model: {plugin: nn}}
  NN/E5:                                 # PETS-style ensemble of 5 members
    override:
      processes:
        - {from: [x0], to: x1, model: {plugin: nn, ensemble: 5}}
        - {from: [x1], to: x2, model: {plugin: nn, ensemble: 5}}
        - {from: [x2], to: x3, model: {plugin: nn, ensemble: 5}}
        - {from: [x3], to: x4, model: {plugin: nn, ensemble: 5}}
