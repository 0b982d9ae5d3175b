"""Wall time and outcomes of pouring episodes (tddp-pouring), over seeds.

    python bench/pouring.py [--seeds 20] [--actions random|reasonable] [--material bouncy]
                            [--receiver default] [--source default] [--scenes v1 v2]
                            [--name pouring] [--skills]

Each seed draws its actions from ``numpy.random.default_rng(1000 + seed)``:

* ``random``: (h_g, pour_x, pour_z) uniformly within the action bounds;
* ``reasonable``: h_g in [0.25, 0.45], pour_x = the receiver's x at x1 + [-0.2, -0.14] (the
  mouth over the receiver's near half), pour_z in [0.3, 0.45];

and runs reset -> grasp -> pour without recording the per-tick history (as the tddp
environment does), once per scene version (``--scenes``, the old ``v1`` and the new ``v2``
by default), the versions in turn for each seed so that a change of load on the shared
machine hits both alike. Reports per episode the end reason, a_rcv, -a_spill, the
receiver's displacement at x2, simulated time, wall time and its split between mj_step
(physics) and everything else (Python: the state machine, per-tick sensing, dm_control's
step wrapper), and per version the median wall time, its ratio to the first version,
physics and Python milliseconds per physics step (and Python per 0.025 s tick), steps per
episode and the end reasons. Targets (issue 26, quiet machine): a median of at most
0.45 s per episode for the bouncy material, 2.5 s for the rough one in the narrow-mouthed
source (``--material rough --source narrow_mouth --actions reasonable``).

``--skills`` compares the two skills instead: per seed, the same (h_g, pour_x, pour_z) and
move to the pouring point, then once tipping and once shaking, each with parameters drawn
uniformly within its bounds from ``default_rng(2000 + seed)``. It reports each skill's
a_rcv − a_spill (the x2 penalty is the same for both: the move is identical), which is
better per seed (shares with Wilson 95 % intervals) and the paired difference
tip − shake with its bootstrap 95 % interval.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _table import report  # noqa: E402
from tddp_pouring import PouringEpisode, scene, stages  # noqa: E402
from tddp_pouring.suite import task_file  # noqa: E402

import tddp  # noqa: E402
from tddp.experiments.statistics import paired_difference, wilson  # noqa: E402

TARGET_WALL = {"rough": 2.5}  # s, median per episode; 0.45 s for the other materials


def target_wall(material: str) -> float:
    """The benchmark's target median wall time per episode for ``material``."""
    return TARGET_WALL.get(material, 0.45)


@functools.cache
def st5_action_bounds() -> np.ndarray:
    """(3, 2) bounds of (h_g, pour_x, pour_z): the St5 task's."""
    graph = tddp.load_task(task_file("st5")).graph
    return np.concatenate([graph.stages[s].action_bounds for s in ("x0", "x1")])


def draw_actions(kind: str, seed: int, receiver_x: float) -> np.ndarray:
    """(h_g, pour_x, pour_z) for one seed."""
    rng = np.random.default_rng(1000 + seed)
    if kind == "random":
        bounds = st5_action_bounds()
        return rng.uniform(bounds[:, 0], bounds[:, 1])
    h_g, dx, pour_z = rng.uniform([0.25, -0.2, 0.3], [0.45, -0.14, 0.45])
    return np.array([h_g, receiver_x + dx, pour_z])


def compare_skills(args) -> None:
    """Tip against shake per seed (``--skills``)."""
    episode = PouringEpisode(
        material=args.material, receiver=args.receiver, source=args.source, record=False
    )
    rows, rewards = [], {"tip": [], "shake": []}
    for seed in range(args.seeds):
        rng = np.random.default_rng(2000 + seed)
        params = {
            skill: rng.uniform(bounds[:, 0], bounds[:, 1])
            for skill, bounds in stages.SKILL_ACTION_BOUNDS.items()
        }
        row = [seed]
        for skill in ("tip", "shake"):
            start = time.perf_counter()
            x0 = episode.reset(seed)["x0"]
            h_g, pour_x, pour_z = draw_actions(args.actions, seed, float(x0[0]))
            episode.grasp(h_g)
            episode.move(pour_x, pour_z)
            x4 = getattr(episode, skill)(*params[skill])["x4"]
            reward = float(stages.amount_reward(x4))
            rewards[skill].append(reward)
            row += [
                " ".join(f"{v:.3g}" for v in params[skill]),
                episode._end_reason,
                round(reward, 4),
                time.perf_counter() - start,
            ]
        better = rewards["tip"][-1] - rewards["shake"][-1]
        rows.append(row + ["tip" if better > 0 else "shake" if better < 0 else "tie"])
    diff = paired_difference(rewards["tip"], rewards["shake"])
    n = args.seeds
    shares = {
        "tip_better": diff.wins,
        "shake_better": diff.losses,
        "ties": diff.ties,
        "tip_better_wilson95": wilson(diff.wins, n),
        "shake_better_wilson95": wilson(diff.losses, n),
    }
    columns = ["seed", "tip params", "tip end", "tip R", "tip wall s"]
    columns += ["shake params", "shake end", "shake R", "shake wall s", "better"]
    summary = {
        "actions": args.actions,
        "material": args.material,
        "receiver": args.receiver,
        "source": args.source,
        "seeds": n,
        "mean_reward": {k: float(np.mean(v)) for k, v in rewards.items()},
        "paired_tip_minus_shake": [diff.mean, diff.low, diff.high],
        **shares,
    }
    report(args.name, columns, rows, extra={"summary": summary})
    print(
        f"{n} seeds ({args.actions} actions, {args.material}, {args.receiver}): tip better in "
        f"{diff.wins} ({100 * diff.wins / n:.0f} %, Wilson 95 % "
        f"{100 * shares['tip_better_wilson95'][0]:.0f}–{100 * shares['tip_better_wilson95'][1]:.0f}"
        f" %), shake better in {diff.losses} ({100 * diff.losses / n:.0f} %, "
        f"{100 * shares['shake_better_wilson95'][0]:.0f}–"
        f"{100 * shares['shake_better_wilson95'][1]:.0f} %), ties {diff.ties}; mean "
        f"a_rcv − a_spill tip − shake {diff.mean:+.4f}, bootstrap 95 % "
        f"[{diff.low:+.4f}, {diff.high:+.4f}]"
    )


def run_scene(args, version: str, seeds) -> dict:
    """One scene version's episodes over ``seeds``: per-episode rows and the totals."""
    start = time.perf_counter()
    episode = PouringEpisode(
        material=args.material,
        receiver=args.receiver,
        source=args.source,
        record=False,
        version=version,
    )
    if episode.physics.version.settled_start:
        episode.settled()  # the reference settling, once per scene: part of the build
    return {"episode": episode, "build": time.perf_counter() - start, "rows": []}


def one_episode(args, run: dict, seed: int) -> None:
    episode = run["episode"]
    start = time.perf_counter()
    x0 = episode.reset(seed)["x0"]
    h_g, pour_x, pour_z = draw_actions(args.actions, seed, float(x0[0]))
    x1 = episode.grasp(h_g)["x1"]
    x = episode.pour(pour_x, pour_z)
    wall = time.perf_counter() - start
    physics = episode.physics
    steps = int(round(physics.data.time / physics.version.timestep))
    raw = episode._raw
    run["rows"].append(
        {
            "seed": seed,
            "h_g": h_g,
            "pour_x": pour_x,
            "pour_z": pour_z,
            "end": episode._end_reason,
            "a_rcv": float(x["x4"][0]),
            "neg_a_spill": float(x["x4"][1]),
            "moved_x2": float(np.hypot(raw["d_rcv_x"], raw["d_rcv_y"])),
            "moved_end": float(np.hypot(*(physics.receiver_position()[:2] - x1[:2]))),
            "sim": float(physics.data.time),
            "wall": wall,
            "physics": physics.step_seconds,
            "steps": steps,
            "ended_early": bool(episode._settled_early),
        }
    )


def summarise(run: dict) -> dict:
    rows = run["rows"]
    walls = np.array([r["wall"] for r in rows])
    physics = np.array([r["physics"] for r in rows])
    steps = np.array([r["steps"] for r in rows])
    ticks = np.array([r["sim"] for r in rows]) / scene.CONTROL_TIMESTEP
    ends = [r["end"] for r in rows]
    return {
        "episodes": len(rows),
        "build_seconds": run["build"],
        "median_wall": float(np.median(walls)),
        "min_wall": float(walls.min()),
        "max_wall": float(walls.max()),
        "median_sim": float(np.median([r["sim"] for r in rows])),
        "physics_ms_per_step": float(1e3 * physics.sum() / steps.sum()),
        "python_ms_per_step": float(1e3 * (walls - physics).sum() / steps.sum()),
        "python_ms_per_tick": float(1e3 * (walls - physics).sum() / ticks.sum()),
        "steps_per_episode": float(np.median(steps)),
        "physics_fraction": float(physics.sum() / walls.sum()),
        "mean_reward": float(np.mean([r["a_rcv"] + r["neg_a_spill"] for r in rows])),
        "end_reasons": {reason: ends.count(reason) for reason in sorted(set(ends))},
        "ended_early": int(sum(r["ended_early"] for r in rows)),
        "moved_x2_over_1cm": int(sum(r["moved_x2"] > 0.01 for r in rows)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--actions", choices=("random", "reasonable"), default="random")
    parser.add_argument("--material", default="bouncy")
    parser.add_argument("--receiver", default="default")
    parser.add_argument("--source", default="default", help="source shape: default, narrow_mouth")
    parser.add_argument(
        "--scenes", nargs="+", default=["v1", "v2"], choices=sorted(scene.SCENES),
        help="scene versions, run seed by seed in turn (default: v1 v2)",
    )  # fmt: skip
    parser.add_argument("--name", default="pouring", help="results file bench/results/NAME.json")
    parser.add_argument("--skills", action="store_true", help="tip against shake per seed")
    args = parser.parse_args()
    if args.skills:
        compare_skills(args)
        return

    runs = {version: run_scene(args, version, range(args.seeds)) for version in args.scenes}
    for seed in range(args.seeds):  # interleaved: a load change hits every version alike
        for run in runs.values():
            one_episode(args, run, seed)
    columns = ["scene", "seed", "h_g", "pour_x", "pour_z", "end", "a_rcv", "-a_spill"]
    columns += ["moved x2 m", "sim s", "wall s", "physics s", "python s", "steps"]
    rows = []
    for version, run in runs.items():
        for r in run["rows"]:
            rows.append(
                [version, r["seed"], round(r["h_g"], 3), round(r["pour_x"], 3),
                 round(r["pour_z"], 3), r["end"], round(r["a_rcv"], 4),
                 round(r["neg_a_spill"], 4), round(r["moved_x2"], 4), r["sim"], r["wall"],
                 r["physics"], r["wall"] - r["physics"], r["steps"]]
            )  # fmt: skip
    summaries = {version: summarise(run) for version, run in runs.items()}
    first = args.scenes[0]
    for summary in summaries.values():
        summary["wall_ratio_to_" + first] = summary["median_wall"] / summaries[first]["median_wall"]
    print()
    report(args.name, columns, rows, extra={"summary": summaries, "load": os.getloadavg()})
    target = target_wall(args.material)
    print(f"\nload average {os.getloadavg()[0]:.1f}; target median <= {target:g} s per episode")
    head = ["scene", "median wall s", "ratio", "physics ms/step", "python ms/step",
            "python ms/tick", "steps/episode", "median sim s", "mean reward", "ends"]  # fmt: skip
    print(" | ".join(head))
    for version, sm in summaries.items():
        ratio = sm["wall_ratio_to_" + first]
        print(
            f"{version} | {sm['median_wall']:.3f} | {ratio:.3f} | "
            f"{sm['physics_ms_per_step']:.4f} | {sm['python_ms_per_step']:.4f} | "
            f"{sm['python_ms_per_tick']:.4f} | {sm['steps_per_episode']:.0f} | "
            f"{sm['median_sim']:.2f} | {sm['mean_reward']:+.4f} | {sm['end_reasons']}"
        )


if __name__ == "__main__":
    main()
