# On-line learning of the skill graph (tip or shake, selected by the plan at x2) against
# always tipping and always shaking (the same graph with one skill; its parameters still
# planned), 10 trials x 100 episodes, on the variant where the choice matters: rough balls
# and a narrow-mouthed source (st5-skills-rough.yaml; `defaults` puts the baselines on it).
# The selection rate over episodes is in each trial's database (branches table;
# `tddp db export`).
name: skills
description: Selecting tip or shake on-line against always-tip and always-shake, 10 x 100 episodes.
task: ../st5-skills-rough.yaml
kind: online
trials: 10
seed: 2016
online: {episodes: 100}
defaults:
  environment: {material: rough, source: narrow_mouth}
conditions:
  Select:
  Always-tip: {task: ../st5-tip.yaml}
  Always-shake: {task: ../st5-shake.yaml}
plots:
  surface: {stage: x1, x: rcv_x, y: pour_x, conditions: [Select, Always-tip, Always-shake]}
