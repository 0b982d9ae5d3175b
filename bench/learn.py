"""The learning loop's own cost, and how an LWR update and a plan grow with experience.

    python bench/learn.py [--episodes 1000] [--sizes 100 1000 10000]

1. Per-episode overhead of ``tddp.learn`` on a 5-stage analytic task (LWR models, the
   ``simulated`` environment): wall time per episode minus the time spent planning, for
   ``--episodes`` episodes; this is database writes, model updates, environment steps and
   bookkeeping.
2. For models holding N samples (one per episode), the time of one LWR update (adding one
   sample) and of one ``gd`` plan from the first stage.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _table import report  # noqa: E402

import tddp  # noqa: E402


@tddp.function_model("bench-truth-1")
def truth1(x, a):
    return np.stack([np.sin(x[:, 0] + a[:, 0]), x[:, 1] * a[:, 0], np.cos(a[:, 0])], 1)


@tddp.function_model("bench-truth-2")
def truth2(x, a):
    return np.stack([x[:, 0] + 0.5 * a[:, 0], np.tanh(x[:, 1] - a[:, 1]), x[:, 2]], 1)


@tddp.function_model("bench-truth-3")
def truth3(x, a):
    return np.stack([x[:, 0] * x[:, 1], x[:, 2] + x[:, 0]], 1)


@tddp.function_model("bench-truth-4")
def truth4(x, a):
    return (x[:, 0] - 0.5 * x[:, 1])[:, None]


def five_stage_task(planner: dict) -> dict:
    """s0 -a0-> s1 -a1-> s2 -> s3 -> s4, states 2-3-3-2-1-D, a smooth nonlinear truth."""

    return {
        "name": "bench-five",
        "stages": {
            "s0": {"state": {"p": [-1, 1], "q": [-1, 1]}, "action": {"u": [-1, 1]}},
            "s1": {
                "state": {"a": None, "b": None, "c": None},
                "action": {"v": [-1, 1], "w": [-1, 1]},
            },
            "s2": {"state": {"d": None, "e": None, "f": None}},
            "s3": {"state": {"g": None, "h": None}},
            "s4": {"state": {"r": None}, "reward": {"plugin": "quadratic", "target": {"r": 0.3}}},
        },
        "processes": [
            {"from": [f"s{i}"], "to": f"s{i + 1}", "model": {"plugin": "lwr"}} for i in range(4)
        ],
        "planner": planner,
        "environment": {
            "plugin": "simulated",
            "truth": {
                f"s{i + 1}": {"plugin": f"bench-truth-{i + 1}", "noise": 1e-4} for i in range(4)
            },
        },
    }


def loop_overhead(episodes: int) -> list:
    task = tddp.load_task(five_stage_task({"plugin": "random", "samples": 1}))
    with tempfile.TemporaryDirectory() as folder:
        began = time.perf_counter()
        result = tddp.learn(task, episodes, Path(folder) / "bench.sqlite", seed=0, progress=False)
        total = time.perf_counter() - began
    planning = sum(e.plan_seconds for e in result.episodes)
    per = (total - planning) / episodes
    return ["loop overhead per episode (ms)", episodes, per * 1e3, total, planning]


def growth(sizes: list[int]) -> list[list]:
    rows = []
    spec = five_stage_task({"plugin": "gd"})
    for size in sizes:
        task = tddp.load_task(spec)
        env = task.environment()
        rng = np.random.default_rng(size)
        samples = {p.index: ([], []) for p in task.graph.processes}
        for episode in range(size):
            states = dict(env.reset(episode))
            actions = {}
            for stage in ("s0", "s1"):
                bounds = task.graph.stages[stage].action_bounds
                actions[stage] = rng.uniform(bounds[:, 0], bounds[:, 1])
                states.update(env.step(stage, actions[stage]))
            for process in task.graph.processes:
                (name,) = process.inputs
                x = np.concatenate([states[name], actions.get(name, np.zeros(0))])
                samples[process.index][0].append(x)
                samples[process.index][1].append(states[process.output])
        for process in task.graph.processes:
            xs, ys = samples[process.index]
            process.model.update(np.array(xs[:-1]), np.array(ys[:-1]))
        model = task.graph.processes[1].model
        xs, ys = samples[1]
        began = time.perf_counter()
        model.update(np.array(xs[-1:]), np.array(ys[-1:]))
        update = time.perf_counter() - began
        state = {"p": 0.2, "q": -0.1}
        times = []
        for seed in range(5):
            began = time.perf_counter()
            task.plan("s0", state, seed=seed)
            times.append(time.perf_counter() - began)
        rows.append(
            [
                "samples per model",
                size,
                update * 1e3,
                float(np.median(times)),
                float(np.min(times)),
                float(np.max(times)),
            ]
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    args = parser.parse_args()
    overhead = loop_overhead(args.episodes)
    print(
        f"{overhead[0]}: {overhead[2]:.3f} ms over {overhead[1]} episodes "
        f"(total {overhead[3]:.1f} s, planning {overhead[4]:.1f} s)\n"
    )
    rows = growth(args.sizes)
    report(
        "learn",
        ["what", "N", "one LWR update (ms)", "plan median (s)", "plan min (s)", "plan max (s)"],
        rows,
        {"loop_overhead_ms_per_episode": overhead[2], "loop_episodes": overhead[1]},
    )


if __name__ == "__main__":
    main()
