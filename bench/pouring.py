"""Wall time and outcomes of pouring episodes (tddp-pouring), over seeds.

    python bench/pouring.py [--seeds 20] [--actions random|reasonable] [--material bouncy]
                            [--receiver default] [--source default] [--name pouring]
                            [--skills]

Each seed draws its actions from ``numpy.random.default_rng(1000 + seed)``:

* ``random``: (h_g, pour_x, pour_z) uniformly within the action bounds;
* ``reasonable``: h_g in [0.25, 0.45], pour_x = the receiver's x at x1 + [-0.2, -0.14] (the
  mouth over the receiver's near half), pour_z in [0.3, 0.45];

and runs reset -> grasp -> pour without recording the per-tick history (as the tddp
environment does). Reports, per episode and as median / min / max: the end reason, a_rcv,
-a_spill, the receiver's displacement at x2 and at the end of the episode, simulated time,
wall time and its split between mj_step (physics) and everything else (Python: the state
machine, per-tick sensing, dm_control's step wrapper). Target: median <= 1.5 s per episode,
and <= 5 s for the rough material (``--material rough --source narrow_mouth``), whose slow
flow makes an episode about 2.5 times as long in simulated time.

``--skills`` compares the two skills instead: per seed, the same (h_g, pour_x, pour_z) and
move to the pouring point, then once tipping and once shaking, each with parameters drawn
uniformly within its bounds from ``default_rng(2000 + seed)``. It reports each skill's
a_rcv − a_spill (the x2 penalty is the same for both: the move is identical), which is
better per seed (shares with Wilson 95 % intervals) and the paired difference
tip − shake with its bootstrap 95 % interval.
"""

from __future__ import annotations

import argparse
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

TARGET_WALL = {"rough": 5.0}  # s, median per episode; 1.5 s for the other materials


def target_wall(material: str) -> float:
    """The benchmark's target median wall time per episode for ``material``."""
    return TARGET_WALL.get(material, 1.5)


def draw_actions(kind: str, seed: int, receiver_x: float) -> np.ndarray:
    """(h_g, pour_x, pour_z) for one seed."""
    rng = np.random.default_rng(1000 + seed)
    if kind == "random":
        graph = tddp.load_task(task_file("st5")).graph  # the task's action bounds
        bounds = np.concatenate([graph.stages[s].action_bounds for s in ("x0", "x1")])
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--actions", choices=("random", "reasonable"), default="random")
    parser.add_argument("--material", default="bouncy")
    parser.add_argument("--receiver", default="default")
    parser.add_argument("--source", default="default", help="source shape: default, narrow_mouth")
    parser.add_argument("--name", default="pouring", help="results file bench/results/NAME.json")
    parser.add_argument("--skills", action="store_true", help="tip against shake per seed")
    args = parser.parse_args()
    if args.skills:
        compare_skills(args)
        return

    start = time.perf_counter()
    episode = PouringEpisode(
        material=args.material, receiver=args.receiver, source=args.source, record=False
    )
    build = time.perf_counter() - start
    rows, walls, physics, sims, moved_x2, moved_end, amounts, ends = ([] for _ in range(8))
    for seed in range(args.seeds):
        start = time.perf_counter()
        x0 = episode.reset(seed)["x0"]
        h_g, pour_x, pour_z = draw_actions(args.actions, seed, float(x0[0]))
        x1 = episode.grasp(h_g)["x1"]
        x = episode.pour(pour_x, pour_z)
        wall = time.perf_counter() - start
        phys = episode.physics.step_seconds
        sim = float(episode.physics.data.time)
        raw = episode._raw
        at_x2 = float(np.hypot(raw["d_rcv_x"], raw["d_rcv_y"]))
        at_end = float(np.hypot(*(episode.physics.receiver_position()[:2] - x1[:2])))
        walls.append(wall)
        physics.append(phys)
        sims.append(sim)
        moved_x2.append(at_x2)
        moved_end.append(at_end)
        amounts.append(float(x["x4"][0]))
        ends.append(episode._end_reason)
        rows.append(
            [
                seed,
                round(h_g, 3),
                round(pour_x, 3),
                round(pour_z, 3),
                episode._end_reason,
                round(float(x["x4"][0]), 4),
                round(float(x["x4"][1]), 4),
                round(at_x2, 4),
                round(at_end, 4),
                sim,
                wall,
                phys,
                wall - phys,
                sim / wall,
            ]
        )
    walls, physics, sims = map(np.array, (walls, physics, sims))
    moved_x2, moved_end, amounts = map(np.array, (moved_x2, moved_end, amounts))
    for name, f in (("median", np.median), ("min", np.min), ("max", np.max)):
        rows.append(
            [
                name,
                *[""] * 4,
                round(float(f(amounts)), 4),
                "",
                round(float(f(moved_x2)), 4),
                round(float(f(moved_end)), 4),
                f(sims),
                f(walls),
                f(physics),
                f(walls - physics),
                f(sims / walls),
            ]
        )
    columns = [
        "seed",
        "h_g",
        "pour_x",
        "pour_z",
        "end",
        "a_rcv",
        "-a_spill",
        "moved x2 m",
        "moved end m",
        "sim s",
        "wall s",
        "physics s",
        "python s",
        "sim/wall",
    ]
    poured = amounts[np.array(ends) == "poured"]
    summary = {
        "actions": args.actions,
        "material": args.material,
        "receiver": args.receiver,
        "source": args.source,
        "solver": scene.SOLVER.get(args.material, "Newton"),
        "episodes": args.seeds,
        "build_seconds": build,
        "median_wall": float(np.median(walls)),
        "min_wall": float(walls.min()),
        "max_wall": float(walls.max()),
        "median_sim": float(np.median(sims)),
        "sim_per_wall": float(sims.sum() / walls.sum()),
        "physics_fraction": float(physics.sum() / walls.sum()),
        "target_wall": target_wall(args.material),
        "end_reasons": {reason: ends.count(reason) for reason in sorted(set(ends))},
        "a_rcv_poured_quantiles": (
            np.quantile(poured, [0.0, 0.1, 0.5, 0.9, 1.0]).tolist() if len(poured) else []
        ),
        "moved_x2_over_1cm": int(np.count_nonzero(moved_x2 > 0.01)),
        "moved_end_over_1cm": int(np.count_nonzero(moved_end > 0.01)),
        "moved_x2_quantiles": np.quantile(moved_x2, [0.5, 0.75, 0.9, 1.0]).tolist(),
        "moved_end_quantiles": np.quantile(moved_end, [0.5, 0.75, 0.9, 1.0]).tolist(),
    }
    report(args.name, columns, rows, extra={"summary": summary})
    median, target = summary["median_wall"], summary["target_wall"]
    print(
        f"scene build {build:.2f} s; median {median:.2f} s per episode "
        f"(min {summary['min_wall']:.2f}, max {summary['max_wall']:.2f}); sim/wall "
        f"{summary['sim_per_wall']:.1f}; physics {100 * summary['physics_fraction']:.0f} % "
        f"of wall; target median <= {target:g} s: {'met' if median <= target else 'NOT met'}"
    )
    print(
        f"ends {summary['end_reasons']}; receiver moved > 1 cm: "
        f"{summary['moved_x2_over_1cm']} of {args.seeds} at x2, "
        f"{summary['moved_end_over_1cm']} at the end"
    )
    if len(poured):
        q = np.round(summary["a_rcv_poured_quantiles"], 3)
        print(f"a_rcv of the {len(poured)} poured episodes: min/10/50/90 %/max {q.tolist()}")


if __name__ == "__main__":
    main()
