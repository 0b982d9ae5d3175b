"""The skill graph of skills.yaml from Python: J of each skill, and the planned choice."""

import tddp

task = tddp.load_task("examples/tutorial-5/skills.yaml")
for x in (0.4, -0.4):
    tip = task.evaluate("start", {"x": x}, {"tip": {"angle": 0.3}}, selections={"start": "tip"})
    shake = task.evaluate(
        "start", {"x": x}, {"shake": {"speed": 0.5}}, selections={"start": "shake"}
    )
    plan = task.plan("start", {"x": x}, seed=0)
    print(
        f"x = {x:+.1f}: J(tip, angle 0.3) = {tip.value:.3f}, "
        f"J(shake, speed 0.5) = {shake.value:.3f}, dJ/dspeed = "
        f"{shake.gradient['shake']['speed']:.3f}; planned: {plan.selections['start']}"
    )
