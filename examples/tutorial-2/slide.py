"""The slide task of tutorial 1, built in Python, evaluated, planned and learned.

python examples/tutorial-2/slide.py [DATABASE]
"""

import sys
import tempfile
from pathlib import Path

import tddp
from tddp import Process, Stage, TaskSpec

spec = TaskSpec(
    name="slide",
    description="Push a puck; it slides and stops; the reward is for stopping at 1.5.",
    stages={
        "start": Stage(state={"x": (0.0, 1.0)}, action={"push": (0.0, 2.0)}),
        "moving": Stage(state={"x": None, "v": None}),
        "stopped": Stage(state={"x": None}, reward={"plugin": "quadratic", "target": {"x": 1.5}}),
    },
    processes=[
        Process(
            inputs=["start"],
            output="moving",
            model={
                "plugin": "linear",
                "A": [[1.0], [0.0]],
                "B": [[0.0], [1.0]],
                "noise": [1e-6, 1e-6],
            },
        ),
        Process(inputs=["moving"], output="stopped", model={"plugin": "lwr"}),
    ],
    planner={"plugin": "gd"},
    environment={
        "plugin": "simulated",
        "truth": {"stopped": {"plugin": "linear", "A": [[1.0, 0.6]], "noise": 1e-4}},
    },
)
task = tddp.load_task(spec)

# The same task as the YAML file of tutorial 1: same hash, so they share databases.
yaml_file = Path(__file__).parents[1] / "tutorial-1" / "slide.yaml"
assert task.hash == tddp.load_task(yaml_file).hash

# Learn 30 episodes on-line (resumed if the database exists).
database = sys.argv[1] if len(sys.argv) > 1 else Path(tempfile.mkdtemp()) / "slide.sqlite"
result = tddp.learn(task, episodes=30, database=database, seed=0)
rewards = result.rewards
print(f"first 10 episodes: mean reward {sum(rewards[:10]) / 10:.4f}")
print(f"last 10 episodes:  mean reward {sum(rewards[-10:]) / 10:.4f}")

# The learned model predicts where the puck stops (well where episodes went: it has
# seen pushes near the best one, not weak ones); J and ∂J/∂a for one push ...
evaluation = task.evaluate("start", {"x": 0.6}, {"start": {"push": 1.4}})
mean, cov = evaluation.beliefs["stopped"]
print(f"push 1.4 from x = 0.6: stops at {mean[0]:.3f} ± {cov[0, 0] ** 0.5:.3f}")
print(f"J = {evaluation.value:.4f}, dJ/dpush = {evaluation.gradient['start']['push']:.4f}")

# ... and the planner finds the push that stops it at 1.5 (0.6 + 0.6 · 1.5 = 1.5).
plan = task.plan("start", {"x": 0.6}, seed=0)
push = plan.actions["start"]["push"]
stop = task.evaluate("start", {"x": 0.6}, plan.actions).beliefs["stopped"][0][0]
print(f"planned push from x = 0.6: {push:.2f}, predicted to stop at {stop:.2f}")
assert abs(push - 1.5) < 0.1
