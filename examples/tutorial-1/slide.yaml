# Slide a puck along a track so that it comes to rest at x = 1.5.
# The push is the only action; after it the puck slides on its own: a stage without an
# action whose process (how far a puck slides) is learned from the episodes.
name: slide
description: Push a puck; it slides and stops; the reward is for stopping at 1.5.
best_reward: 0.0                 # -(x - 1.5)², so 0 when it stops exactly at 1.5
stages:
  start:
    state:  {x: [0.0, 1.0]}           # where the puck is; drawn uniformly per episode
    action: {push: [0.0, 2.0]}        # the speed given to it
  moving:
    state:  {x: null, v: null}        # position and speed just after the push
  stopped:
    state:  {x: null}                 # where it comes to rest
    reward: {plugin: quadratic, target: {x: 1.5}}
processes:
  # Known: the push sets the speed and leaves the position.
  - from: [start]
    to: moving
    model: {plugin: linear, A: [[1.0], [0.0]], B: [[0.0], [1.0]], noise: [1.0e-6, 1.0e-6]}
  # Unknown: learned by locally weighted regression.
  - from: [moving]
    to: stopped
    model: {plugin: lwr}
evaluation: {kind: sum}
planner: {plugin: gd}
environment:
  plugin: simulated
  truth:
    # What the track really does: the puck slides 0.6 per unit of speed, a little noisily.
    stopped: {plugin: linear, A: [[1.0, 0.6]], noise: 1.0e-4}
