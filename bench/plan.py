"""Planners on an LWR chain shaped like the pouring decomposition (Sec. IV-A).

    python bench/plan.py [--seeds 20] [--samples 90 30] [--conditions ...] [--separate-models]
        [--baseline Grad/Full ...] [--extra JSON] [--profile 25]

States 2-D, 3-D, 5-D, 4-D, 2-D; actions 1-D at the first stage, 2-D at the second, none
after. The true processes are fixed smooth nonlinear functions; LWR models are learned
from 90 (Model-1) and 30 (Model-2) random episodes of them, which also fill the database.
For every condition × seed the plan is made on the learned models and its actions are
scored on the true functions; the true optimum is found by a dense grid plus local
refinement. Each condition first makes one untimed warm-up plan (imports, compiled
kernels, caches), so that the times are those of a running planner; then the seeds
are planned in turn by every condition, so that all share the machine's load alike.
Reports plan time (median, min, max) and true J (mean, min, max).
``--profile N`` also prints the N most expensive functions (cumulative time, cProfile)
of each condition's plan calls; the times then include the profiler's overhead.
Every condition is also compared with each ``--baseline`` (Grad/Full) seed by seed: the
mean paired difference of true J with a bootstrap 95 % interval, the wins, losses and
ties, and the ratio of median times (the ``paired`` table). ``--separate-models`` gives
every seed its own models, learned from its own random episodes, so that the differences
are over model databases, not only over planner seeds on one database.

BLAS runs on one thread (unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS say otherwise):
on a shared 2-core machine a multi-threaded factorisation of a K×K matrix stalls
whenever the other core is busy (ilqr's box QP at K = 100 took 30× longer).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))

from _table import report  # noqa: E402

import tddp  # noqa: E402
from tddp.experiments.statistics import paired_difference  # noqa: E402

START = np.array([0.3, 0.6])
A0_BOUNDS = [(0.0, 1.0)]
A1_BOUNDS = [(-1.0, 1.0), (0.0, 1.0)]


# -- the true processes (vectorised over a batch) ---------------------------------------
def f0(x, a):  # x0 (2) + a0 (1) -> x1 (3): receiver position moves with the grasp height
    h = a[:, 0]
    return np.stack([x[:, 0] + 0.1 * np.sin(3 * h), x[:, 1] - 0.1 * h**2, h], axis=1)


def f1(x, a):  # x1 (3) + a1 (2) -> x2 (5): relative pouring position, receiver motion
    px, pz = a[:, 0], a[:, 1]
    return np.stack(
        [
            np.tanh(0.5 * px * x[:, 2]),
            0.3 * pz**2 - 0.1 * x[:, 1],
            0.5 * np.sin(px),
            px - x[:, 0],
            pz - 0.5 * x[:, 2],
        ],
        axis=1,
    )


def f2(x, a):  # x2 (5) -> x3 (4): flow position, width and height
    return np.stack(
        [
            x[:, 3] + 0.2 * x[:, 0],
            x[:, 4] * (1 + x[:, 1]),
            x[:, 2] ** 2 + 0.05,
            x[:, 4] - 0.1 * x[:, 0],
        ],
        axis=1,
    )


def f3(x, a):  # x3 (4) -> x4 (2): amount received, minus the spill
    flow = np.exp(-(x[:, 0] ** 2 + (x[:, 1] - 0.2) ** 2) / 0.2)
    return np.stack([flow, -x[:, 2] - 0.5 * (x[:, 3] - 0.1) ** 2], axis=1)


TRUE = [f0, f1, f2, f3]
MOVE_WEIGHT = 0.5  # penalty on the receiver motion at x2 (as the paper's reward)


def true_reward(x2, x4):
    return x4[:, 0] + x4[:, 1] - MOVE_WEIGHT * (x2[:, 0] ** 2 + x2[:, 1] ** 2)


def true_rollout(x0, a0, a1):
    x1 = f0(x0, a0)
    x2 = f1(x1, a1)
    x3 = f2(x2, None)
    x4 = f3(x3, None)
    return [x0, x1, x2, x3, x4]


def true_j(x0, actions):
    """True J for actions (B, 3) = [a0, a1] from start state x0 (2,)."""
    actions = np.atleast_2d(actions)
    xs = true_rollout(np.broadcast_to(x0, (len(actions), 2)), actions[:, :1], actions[:, 1:])
    return true_reward(xs[2], xs[4])


def true_optimum(x0):
    grid = np.stack(
        np.meshgrid(
            np.linspace(0, 1, 41), np.linspace(-1, 1, 81), np.linspace(0, 1, 41), indexing="ij"
        ),
        -1,
    ).reshape(-1, 3)
    values = true_j(x0, grid)
    best = grid[np.argmax(values)]
    bounds = A0_BOUNDS + A1_BOUNDS
    result = minimize(lambda a: -true_j(x0, a)[0], best, bounds=bounds, method="L-BFGS-B")
    return result.x, float(-result.fun)


# -- the task on learned models ------------------------------------------------------------
def task_spec(expectation: bool) -> dict:
    lwr = {"plugin": "lwr", "expectation": expectation}
    return {
        "name": "pouring-like",
        "stages": {
            "x0": {"state": {"rx": [0, 1], "ry": [0, 1]}, "action": {"h": list(A0_BOUNDS[0])}},
            "x1": {
                "state": {"rx": None, "ry": None, "h": None},
                "action": {"px": list(A1_BOUNDS[0]), "pz": list(A1_BOUNDS[1])},
            },
            "x2": {
                "state": {"dx": None, "dy": None, "v": None, "ox": None, "oz": None},
                "reward": {"plugin": "quadratic", "weight": {"dx": MOVE_WEIGHT, "dy": MOVE_WEIGHT}},
            },
            "x3": {"state": {"fx": None, "fy": None, "w": None, "z": None}},
            "x4": {
                "state": {"amount": None, "spill": None},
                "reward": {"plugin": "linear", "weight": {"amount": 1.0, "spill": 1.0}},
            },
        },
        "processes": [
            {"from": ["x0"], "to": "x1", "model": lwr},
            {"from": ["x1"], "to": "x2", "model": lwr},
            {"from": ["x2"], "to": "x3", "model": lwr},
            {"from": ["x3"], "to": "x4", "model": lwr},
        ],
    }


class Episodes:
    """The training episodes as a database (best_episodes / observations / actions_from)."""

    def __init__(self, states, actions, rewards):
        self.states, self.actions, self.rewards = states, actions, rewards

    def best_episodes(self, k, min_reward=None):
        order = np.argsort(-self.rewards, kind="stable")
        rows = [
            type("Row", (), {"id": int(i), "total_reward": float(self.rewards[i])})()
            for i in order
            if min_reward is None or self.rewards[i] >= min_reward
        ]
        return rows[:k]

    def observations(self, episode):
        out = {}
        for n, name in enumerate(["x0", "x1", "x2", "x3", "x4"]):
            obs = type("Observation", (), {})()
            obs.state = self.states[n][episode]
            obs.action = self.actions.get(name, [None] * (episode + 1))[episode]
            out[name] = obs
        return out

    def actions_from(self, episode, stages):
        recorded = self.observations(episode)
        return {s: recorded[s].action for s in stages if recorded[s].action is not None}


def learned_task(samples: int, expectation: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(0, 1, (samples, 2))
    a0 = rng.uniform(0, 1, (samples, 1))
    a1 = np.stack([rng.uniform(-1, 1, samples), rng.uniform(0, 1, samples)], 1)
    xs = true_rollout(x0, a0, a1)
    xs = [xs[0]] + [x + rng.normal(0, 0.005, x.shape) for x in xs[1:]]  # sensor noise
    task = tddp.load_task(task_spec(expectation))
    inputs = [np.hstack([xs[0], a0]), np.hstack([xs[1], a1]), xs[2], xs[3]]
    for process, x_in, x_out in zip(task.graph.processes, inputs, xs[1:], strict=True):
        process.model.update(x_in, x_out)
    database = Episodes(xs, {"x0": a0, "x1": a1}, true_reward(xs[2], xs[4]))
    return task, database


CONDITIONS = {
    "Grad/Full": ({"plugin": "gd"}, True),
    "Grad/Full/Sequential": ({"plugin": "gd", "sweep": "sequential"}, True),
    "Grad/Full/OneStep": ({"plugin": "gd", "reference": "one_step"}, True),
    "Grad/Light": ({"plugin": "gd", "criteria": ["ref", "evaluation"]}, True),
    "Grad/Light/OneStep": (
        {"plugin": "gd", "criteria": ["ref", "evaluation"], "reference": "one_step"},
        True,
    ),
    "Grad/NoLWRex": ({"plugin": "gd"}, False),
    "Grad/NoDBInit": ({"plugin": "gd", "database_init": False}, True),
    "Grad/NoRef": ({"plugin": "gd", "references": False}, True),
    "Grad/Single": ({"plugin": "gd", "criteria": ["evaluation"]}, True),
    "CMA/DBInit": ({"plugin": "cma"}, True),
    "CMA/NoDBInit": ({"plugin": "cma", "database_init": False}, True),
    "iLQR/DBInit": ({"plugin": "ilqr"}, True),
}
#: Seed of the untimed plan made first in every condition (imports, compilation, caches).
WARM_UP_SEED = 10_000


def warm_up_references(task, database, planner, count: int) -> list[float]:
    """Plan from the start states of the database's first ``count`` episodes (untimed).

    Returns, per plan, the largest move of a stage's best reference state in units of
    its box side (the box as it was after that plan) — 0 once the references settle.
    """
    search = getattr(planner, "search", None)
    moves = []
    before = None
    for episode in range(min(count, len(database.rewards))):
        start = database.states[0][episode]
        task.plan("x0", start, database=database, seed=WARM_UP_SEED + 1 + episode, planner=planner)
        if search is None:
            continue
        now = {s: search.best(s).copy() for s in search.points}
        if before is not None:
            moves.append(
                max(
                    float(np.max(np.abs(now[s] - before[s]) / np.diff(search.box(s), axis=1)[:, 0]))
                    for s in now
                    if s in before and s != "x0"
                )
            )
        before = now
    return moves


def comparisons(raw: dict, baselines: list[str], models: list[str]) -> list[dict]:
    """Every condition against each of ``baselines`` on the same seeds: Δ true J (mean,
    bootstrap 95 % interval, wins/losses/ties), and the ratio of median times."""
    out = []
    for baseline in baselines:
        for model_name in models:
            base = raw.get(f"{model_name} {baseline}")
            if base is None:
                continue
            for key, run in raw.items():
                name = key[len(model_name) + 1 :]
                if not key.startswith(model_name + " ") or name == baseline:
                    continue
                diff = paired_difference(run["true_j"], base["true_j"])
                out.append(
                    {
                        "models": model_name,
                        "condition": name,
                        "baseline": baseline,
                        "Δ true J": diff.mean,
                        "95 % CI": [diff.low, diff.high],
                        "wins/losses/ties": [diff.wins, diff.losses, diff.ties],
                        "median time ratio": float(
                            np.median(run["seconds"]) / np.median(base["seconds"])
                        ),
                    }
                )
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--samples", type=int, nargs="+", default=[90, 30])
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS))
    parser.add_argument("--extra", default="{}", help="JSON options added to every gd block")
    parser.add_argument(
        "--baseline",
        nargs="+",
        default=["Grad/Full"],
        help="conditions the others are compared with, seed by seed (paired table)",
    )
    parser.add_argument(
        "--separate-models",
        action="store_true",
        help="every seed learns its own models from its own random episodes (seed + 1), "
        "so the paired differences are over model databases, not only planner seeds",
    )
    parser.add_argument(
        "--reference-warmup",
        type=int,
        default=0,
        metavar="K",
        help="before the measured plan, the planner plans (untimed) from the start states "
        "of the database's first K episodes, as an on-line run would have, so that its "
        "reference states are trained; records how far the references moved per plan",
    )
    parser.add_argument(
        "--profile", type=int, default=0, metavar="N", help="print the N costliest functions"
    )
    args = parser.parse_args(argv)
    import json

    extra = json.loads(args.extra)
    _, optimum = true_optimum(START)
    rows, raw, models = [], {}, []
    for samples in args.samples:
        model_name = {90: "Model-1", 30: "Model-2"}.get(samples, f"{samples} samples")
        models.append(model_name)
        flags = {CONDITIONS[name][1] for name in args.conditions}
        tasks = {flag: learned_task(samples, flag) for flag in flags}
        blocks = {}
        for name in args.conditions:
            block, expectation = CONDITIONS[name]
            if block["plugin"] == "gd":
                block = {**block, **extra}
            blocks[name] = block, expectation
            task, database = tasks[expectation]
            warm_up = task.planner(block)
            task.plan("x0", START, database=database, seed=WARM_UP_SEED, planner=warm_up)
        runs = {name: {"seconds": [], "true_j": [], "predicted_j": []} for name in blocks}
        profiles = {name: cProfile.Profile() for name in blocks} if args.profile else {}
        # Seed by seed, every condition in turn: they share the machine's load alike.
        for seed in range(args.seeds):
            if args.separate_models:
                tasks = {flag: learned_task(samples, flag, seed=seed + 1) for flag in flags}
            for name, (block, expectation) in blocks.items():
                task, database = tasks[expectation]
                planner = task.planner(block)  # fresh: references start anew per trial
                if args.reference_warmup:
                    moves = warm_up_references(task, database, planner, args.reference_warmup)
                    runs[name].setdefault("reference_moves", []).append(moves)
                profile = profiles.get(name)
                if profile is not None:
                    profile.enable()
                began = time.perf_counter()
                plan = task.plan("x0", START, database=database, seed=seed, planner=planner)
                runs[name]["seconds"].append(time.perf_counter() - began)
                if profile is not None:
                    profile.disable()
                runs[name]["true_j"].append(float(true_j(START, plan.vector)[0]))
                runs[name]["predicted_j"].append(plan.value)
        for name, run in runs.items():
            times, values = np.array(run["seconds"]), np.array(run["true_j"])
            rows.append(
                [
                    model_name,
                    name,
                    np.median(times),
                    times.min(),
                    times.max(),
                    values.mean(),
                    values.min(),
                    values.max(),
                    np.mean(run["predicted_j"]),
                ]
            )
            raw[f"{model_name} {name}"] = run
            print(
                f"  {model_name} {name}: {np.median(times):.3f} s, J {values.mean():.4f}",
                file=sys.stderr,
            )
            if name in profiles:
                print(f"-- profile: {model_name} {name}, {args.seeds} plans", file=sys.stderr)
                stats = pstats.Stats(profiles[name], stream=sys.stderr)
                stats.sort_stats("cumulative").print_stats(args.profile)
    columns = [
        "models",
        "condition",
        "median s",
        "min s",
        "max s",
        "mean true J",
        "min true J",
        "max true J",
        "mean predicted J",
    ]
    paired_rows = comparisons(raw, args.baseline, models)
    report(
        "plan",
        columns,
        rows,
        {
            "true_optimum": optimum,
            "seeds": args.seeds,
            "separate_models": args.separate_models,
            "reference_warmup": args.reference_warmup,
            "extra": extra,
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
            "start": START.tolist(),
            "paired": paired_rows,
            "runs": raw,
        },
    )
    print(f"true optimum J = {optimum:.4f}")
    if paired_rows:
        print(f"\npaired over {args.seeds} seeds (bootstrap 95 % CI, wins/losses/ties):")
        for row in paired_rows:
            low, high = row["95 % CI"]
            wins, losses, ties = row["wins/losses/ties"]
            print(
                f"  {row['models']} {row['condition']} − {row['baseline']}: Δ true J "
                f"{row['Δ true J']:+.4f} [{low:+.4f}, {high:+.4f}], {wins}/{losses}/{ties}, "
                f"median time × {row['median time ratio']:.2f}"
            )


if __name__ == "__main__":
    main()
