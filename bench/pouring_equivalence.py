"""Old against new pouring scene (v1 against v2): are the outcomes the same in distribution?

    nice -n 10 python bench/pouring_equivalence.py [--seeds 200] [--landscape] [--name NAME]
    python bench/pouring_equivalence.py --seeds 40 --write-reference FILE   # the tests' data

Outcomes are chaotic (a 1e-9 m nudge changes a count), so the faster scene is accepted on
distributions, not on single episodes. Two sets of episodes, each run on both scenes with
the same actions:

* ``random``: seeds 0…N−1 with (h_g, pour_x, pour_z) drawn as bench/pouring.py's
  ``random`` actions (the same draws for both scenes; the receiver comes from the seed);
* ``landscape`` (``--landscape``): the 250 grid episodes of paper/why-st5's true St5
  landscape (7 receiver x × 15 pour_x × 2 receiver y, and the fine pass of 20 pour_x × 2
  at the middle receiver x; h_g 0.45, pour_z 0.37, seed 0). The old scene's episodes are
  the ones stored in ``landscape.json`` (simulated on v1); three of them are re-run here
  and must come back bit for bit, which shows that the stored ones are v1's.

The reward is the St5 task's: a_rcv − a_spill plus the receiver penalty at x2. Checks
(`compare`), each printed as a row with its verdict:

* the paired mean reward difference new − old with its bootstrap 95 % interval
  (`tddp.experiments.statistics.paired_difference`) inside ± ``tolerance`` (0.02);
* two-sample tests of the reward distributions (Kolmogorov–Smirnov and the k-sample
  Anderson–Darling of scipy) with p above ``alpha`` (0.05);
* push rate (receiver moved > 1 cm by x2), spill rate (5 or more balls spilled) and each
  end reason's rate: each scene's rate inside the other's Wilson 95 % interval;
* landscape only: the ridge's slope (best pour_x over receiver x, a line fit with its
  standard error) and the mean width of the positive window over the receiver x (bootstrap
  over the 7 rows), each inside the other's 95 % interval.

Writes bench/results/NAME.json (every episode's outcome and every check).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).parent))

from tddp_pouring import PouringEpisode, stages  # noqa: E402

from tddp.experiments.statistics import paired_difference, wilson  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PUSH_LIMIT = 0.01  # m by x2, as paper/why-st5/measures.py
SPILL_BALLS = 5  # sm1's spill rule
END_REASONS = ("poured", "spilled", "timeout", "empty")


def why_st5() -> Path:
    """The folder of the why-st5 analysis (paper/ or, before the move, results/)."""
    for folder in ("paper", "results"):
        path = ROOT / folder / "why-st5"
        if (path / "landscape.json").exists():
            return path
    raise FileNotFoundError("why-st5/landscape.json is neither under paper/ nor results/")


def measures():
    """paper/why-st5/measures.py (window, best_x, line_fit), loaded read-only by path."""
    spec = importlib.util.spec_from_file_location("why_st5_measures", why_st5() / "measures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def outcome(episode: PouringEpisode, states: dict) -> dict:
    """One finished episode's outcome: the St5 reward and what the checks count."""
    x2, x4 = states["x2"], states["x4"]
    penalty = float(stages.receiver_penalty(x2))
    amount = float(stages.amount_reward(x4))
    return {
        "reward": penalty + amount,
        "amount": amount,
        "pushed": math.hypot(math.tan(x2[0]), math.tan(x2[1])) > PUSH_LIMIT,
        "spilled": int(round(-x4[1] / stages.AMOUNT_PER_BALL)) >= SPILL_BALLS,
        "end": episode._end_reason,
        "sim": float(episode.physics.data.time),
        "ended_early": bool(getattr(episode, "_settled_early", False)),
    }


def run(episode: PouringEpisode, seed: int, actions) -> dict:
    """One episode; ``actions(x0)`` gives (h_g, pour_x, pour_z) from the receiver at x0."""
    began = time.perf_counter()
    states = episode.reset(seed)
    h_g, pour_x, pour_z = actions(states["x0"])
    states |= episode.grasp(h_g)
    states |= episode.pour(pour_x, pour_z)
    row = outcome(episode, states)
    row.update(seed=int(seed), h_g=float(h_g), pour_x=float(pour_x), pour_z=float(pour_z))
    row.update(wall=time.perf_counter() - began, x0=states["x0"].tolist())
    return row


def random_episodes(episode: PouringEpisode, seeds, actions: str = "random") -> list[dict]:
    """bench/pouring.py's actions for each seed, on ``episode``'s scene."""
    from pouring import draw_actions

    return [
        run(episode, seed, lambda x0, s=seed: draw_actions(actions, s, float(x0[0])))
        for seed in seeds
    ]


def landscape_cells() -> tuple[list[dict], dict]:
    """The stored landscape's 250 grid episodes (v1) and its grid."""
    data = json.loads((why_st5() / "landscape.json").read_text())
    cells = [dict(c, part="cells") for c in data["cells"]]
    cells += [dict(c, part="fine") for c in data["fine"]]
    return cells, data


def landscape_episode(cell: dict, version: str) -> dict:
    """One landscape cell on ``version``: the receiver fixed at the cell's grid point."""
    x, y = cell["grid_rcv_x"], cell["grid_rcv_y"]
    episode = PouringEpisode(
        record=False, version=version, receiver_x_range=(x, x), receiver_y_range=(y, y)
    )
    chosen = (cell["h_g"], cell["pour_x"], cell["pour_z"])
    row = run(episode, cell["seed"], lambda x0: chosen)
    row.update(grid_rcv_x=x, grid_rcv_y=y, part=cell["part"])
    return row


def stored_outcome(cell: dict) -> dict:
    """A stored landscape cell as an outcome row."""
    x2, x4 = np.array(cell["states"]["x2"]), np.array(cell["states"]["x4"])
    return {
        "reward": float(cell["reward"]),
        "amount": float(stages.amount_reward(x4)),
        "pushed": math.hypot(math.tan(x2[0]), math.tan(x2[1])) > PUSH_LIMIT,
        "spilled": int(round(-x4[1] / stages.AMOUNT_PER_BALL)) >= SPILL_BALLS,
        "end": cell["end_reason"],
        "sim": cell["sim_time"],
        "seed": cell["seed"],
        "pour_x": cell["pour_x"],
        "grid_rcv_x": cell["grid_rcv_x"],
        "grid_rcv_y": cell["grid_rcv_y"],
        "part": cell["part"],
    }


# --- the statistics ------------------------------------------------------------------
def _rate_check(name: str, old: list[bool], new: list[bool]) -> dict:
    n_old, n_new = len(old), len(new)
    k_old, k_new = int(sum(old)), int(sum(new))
    lo_old, hi_old = wilson(k_old, n_old)
    lo_new, hi_new = wilson(k_new, n_new)
    p_old, p_new = k_old / n_old, k_new / n_new
    passed = lo_old <= p_new <= hi_old and lo_new <= p_old <= hi_new
    return {
        "check": f"{name} rate",
        "old": f"{p_old:.3f} [{lo_old:.3f}, {hi_old:.3f}]",
        "new": f"{p_new:.3f} [{lo_new:.3f}, {hi_new:.3f}]",
        "criterion": "each inside the other's Wilson 95 %",
        "passed": bool(passed),
    }


def compare(old: list[dict], new: list[dict], tolerance: float = 0.02, alpha: float = 0.05):
    """The checks of old against new outcome rows (paired by position): a list of rows
    ``{check, old, new, criterion, passed}``."""
    if len(old) != len(new) or not old:
        raise ValueError(f"compare: {len(old)} old and {len(new)} new outcomes; need equal, > 0")
    a = np.array([r["reward"] for r in old])
    b = np.array([r["reward"] for r in new])
    diff = paired_difference(b, a)
    rows = [
        {
            "check": "mean reward new − old",
            "old": f"{a.mean():+.4f}",
            "new": f"{b.mean():+.4f}",
            "value": f"{diff.mean:+.4f} [{diff.low:+.4f}, {diff.high:+.4f}]",
            "criterion": f"95 % interval inside ±{tolerance:g}",
            "passed": bool(-tolerance <= diff.low and diff.high <= tolerance),
        }
    ]
    ks = stats.ks_2samp(a, b)
    rows.append(
        {
            "check": "rewards, Kolmogorov–Smirnov",
            "value": f"D {ks.statistic:.3f}, p {ks.pvalue:.3f}",
            "criterion": f"p > {alpha:g}",
            "passed": bool(ks.pvalue > alpha),
        }
    )
    if len(np.unique(np.concatenate([a, b]))) > 1:
        ad = stats.anderson_ksamp([a, b], method=stats.PermutationMethod(n_resamples=2000,
                                  random_state=0))  # fmt: skip
        rows.append(
            {
                "check": "rewards, Anderson–Darling",
                "value": f"A {ad.statistic:.3f}, p {ad.pvalue:.3f}",
                "criterion": f"p > {alpha:g}",
                "passed": bool(ad.pvalue > alpha),
            }
        )
    rows.append(_rate_check("push", [r["pushed"] for r in old], [r["pushed"] for r in new]))
    rows.append(_rate_check("spill", [r["spilled"] for r in old], [r["spilled"] for r in new]))
    for reason in END_REASONS:
        rows.append(
            _rate_check(
                f"end '{reason}'",
                [r["end"] == reason for r in old],
                [r["end"] == reason for r in new],
            )
        )
    return rows


def landscape_summary(rows: list[dict], grid: dict, fine_grid: dict) -> dict:
    """Ridge slope (line fit of the best pour_x per receiver x) and positive windows."""
    m = measures()
    per = []
    for x in grid["rcv_x"]:
        mean = []
        for p in grid["pour_x"]:
            got = [r["reward"] for r in rows if r["part"] == "cells" and r["grid_rcv_x"] == x
                   and r["pour_x"] == p]  # fmt: skip
            mean.append(float(np.mean(got)))
        mean = np.array(mean)
        per.append(
            {
                "rcv_x": x,
                "best_pour_x": m.best_x(grid["pour_x"], mean),
                "width_positive": m.width(m.window(grid["pour_x"], mean, 0.0)),
            }
        )
    line = m.line_fit([e["rcv_x"] for e in per], [e["best_pour_x"] for e in per])
    widths = np.array([e["width_positive"] for e in per])
    rng = np.random.default_rng(0)
    boot = widths[rng.integers(0, len(widths), (10_000, len(widths)))].mean(axis=1)
    fine = [r for r in rows if r["part"] == "fine"]
    fine_mean = [
        float(np.mean([r["reward"] for r in fine if r["pour_x"] == p])) for p in fine_grid["pour_x"]
    ]
    return {
        "per_rcv_x": per,
        "slope": line["slope"],
        "slope_interval": [
            line["slope"] - 1.96 * line["slope_se"],
            line["slope"] + 1.96 * line["slope_se"],
        ],  # fmt: skip
        "window_mean": float(widths.mean()),
        "window_interval": np.quantile(boot, [0.025, 0.975]).tolist(),
        "fine_width_positive": m.width(m.window(fine_grid["pour_x"], fine_mean, 0.0)),
    }


def landscape_checks(old: dict, new: dict) -> list[dict]:
    rows = []
    for key, name in (("slope", "ridge slope"), ("window", "positive window, mean width m")):
        value_old = old[key] if key == "slope" else old["window_mean"]
        value_new = new[key] if key == "slope" else new["window_mean"]
        lo_o, hi_o = old[f"{key}_interval"]
        lo_n, hi_n = new[f"{key}_interval"]
        rows.append(
            {
                "check": f"landscape {name}",
                "old": f"{value_old:.3f} [{lo_o:.3f}, {hi_o:.3f}]",
                "new": f"{value_new:.3f} [{lo_n:.3f}, {hi_n:.3f}]",
                "criterion": "each inside the other's 95 %",
                "passed": bool(lo_o <= value_new <= hi_o and lo_n <= value_old <= hi_n),
            }
        )
    return rows


def print_table(title: str, rows: list[dict]) -> None:
    print(f"\n{title}\n")
    print("| check | old | new | difference / test | criterion | passed |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['check']} | {r.get('old', '')} | {r.get('new', '')} | {r.get('value', '')} "
            f"| {r['criterion']} | {'yes' if r['passed'] else 'NO'} |"
        )


def combine(paths: list[Path], name: str) -> int:
    """Parts of a run made in several processes (random seeds on one side or both, and
    landscape cells, also from parts stopped early: their ``.partial.json``), with the
    checks over every episode that both scenes ran."""
    parts = [json.loads(p.read_text()) for p in paths]
    out = {"old": "v1", "new": "v2", "parts": [str(p) for p in paths]}
    old, new, land_old, land_new = {}, {}, {}, {}
    for p in parts:
        if "random" in p:
            old |= {r["seed"]: r for r in p["random"]["old"]}
            new |= {r["seed"]: r for r in p["random"]["new"]}
            out["old"], out["new"] = p["old"], p["new"]
        if isinstance(p.get("old"), list):  # a landscape part
            land_old |= {r["index"]: r for r in p["old"]}
            land_new |= {r["index"]: r for r in p["new"]}
    seeds = sorted(set(old) & set(new))  # paired by seed
    old, new = [old[k] for k in seeds], [new[k] for k in seeds]
    cells = sorted(set(land_old) & set(land_new))
    land_old, land_new = [land_old[k] for k in cells], [land_new[k] for k in cells]
    out["seeds"], out["landscape_cells"] = seeds, cells
    out["random"] = {"old": old, "new": new}
    out["landscape"] = {"old": land_old, "new": land_new}
    out["checks"] = {"random": compare(old, new)}
    if cells:
        out["checks"]["landscape"] = compare(land_old, land_new)
        if len(cells) == len(landscape_cells()[0]):  # the whole grid: the ridge too
            data = landscape_cells()[1]
            summary = {
                side: landscape_summary(rows, data["grid"], data["fine_grid"])
                for side, rows in (("old", land_old), ("new", land_new))
            }
            out["landscape_summary"] = summary
            out["checks"]["landscape"] += landscape_checks(summary["old"], summary["new"])
        out["checks"]["all"] = compare(old + land_old, new + land_new)
    out["median_wall_random"] = {
        side: float(np.median([r["wall"] for r in out["random"][side]])) for side in ("old", "new")
    }
    out["passed"] = all(r["passed"] for rows in out["checks"].values() for r in rows)
    out["wall_seconds"] = sum(p.get("wall_seconds", 0.0) for p in parts)
    print(f"{len(seeds)} random-action seeds and {len(cells)} landscape cells on both scenes")
    report_checks(out, len(old), name, len(cells))
    return 0 if out["passed"] else 1


def report_checks(out: dict, n: int, name: str, cells: int = 250) -> None:
    for part, rows in out["checks"].items():
        what = {"random": f"{n} random-action seeds", "landscape": f"{cells} landscape cells",
                "all": "all episodes"}[part]  # fmt: skip
        print_table(f"{out['old']} against {out['new']}: {what}", rows)
    walls = out.get("median_wall_random", {})
    if walls:
        print(
            f"\nmedian wall per random episode: old {walls['old']:.3f} s, new {walls['new']:.3f} s"
        )
    print(f"equivalent: {'yes' if out['passed'] else 'NO'} ({out['wall_seconds']:.0f} s)")
    path = ROOT / "bench" / "results" / f"{name}.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))
    print(f"written {path}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=200, help="random-action seeds 0..N-1")
    parser.add_argument("--first", type=int, default=0, help="the first seed (default 0)")
    parser.add_argument(
        "--landscape-part", default="0/1", metavar="K/M",
        help="run only the landscape cells whose index is K modulo M (to run it in parts)",
    )  # fmt: skip
    parser.add_argument("--landscape", action="store_true", help="also the 250 landscape cells")
    parser.add_argument("--old", default="v1")
    parser.add_argument("--new", default="v2")
    parser.add_argument("--name", default="pouring_equivalence")
    parser.add_argument(
        "--write-reference", type=Path, default=None,
        help="write the old scene's random-action outcomes (the tests' data)",
    )  # fmt: skip
    parser.add_argument(
        "--side", choices=("both", "old", "new"), default="both",
        help="run the random seeds on one scene only (to run the sides in two processes)",
    )  # fmt: skip
    parser.add_argument(
        "--combine", nargs="+", type=Path, default=None, metavar="JSON",
        help="join earlier runs' JSON (random seeds on both sides or on one side each, and "
        "one with --landscape) and check all their episodes together",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.combine:
        return combine(args.combine, args.name)
    began = time.perf_counter()
    old_episode = PouringEpisode(record=False, version=args.old)
    new_episode = PouringEpisode(record=False, version=args.new)
    seeds = range(args.first, args.first + args.seeds)
    old, new = [], []
    partial = ROOT / "bench" / "results" / f"{args.name}.partial.json"
    partial.parent.mkdir(exist_ok=True)
    for seed in seeds:  # in turn, so that a change of load hits both scenes alike
        if args.side != "new":
            old += random_episodes(old_episode, [seed])
        if args.side != "old":
            new += random_episodes(new_episode, [seed])
        # after every seed, so that a part stopped early still counts (--combine)
        partial.write_text(json.dumps({"old": args.old, "new": args.new, "wall_seconds":
                           time.perf_counter() - began, "random": {"old": old, "new": new}},
                           default=float))  # fmt: skip
        if seed % 20 == 19:
            print(f"{seed + 1} seeds, {time.perf_counter() - began:.0f} s", flush=True)
    if args.write_reference:
        keep = ("seed", "h_g", "pour_x", "pour_z", "reward", "pushed", "spilled", "end")
        reference = {"scene": args.old, "actions": "random",
                     "outcomes": [{k: r[k] for k in keep} for r in old]}  # fmt: skip
        args.write_reference.write_text(json.dumps(reference, indent=1) + "\n")
        print(f"wrote {args.write_reference}")
    out = {
        "old": args.old,
        "new": args.new,
        "seeds": args.seeds,
        "random": {"old": old, "new": new},
        "load_start": os.getloadavg(),
    }
    checks = {"random": compare(old, new)} if old and new else {}
    walls = {
        v: float(np.median([r["wall"] for r in rows])) if rows else float("nan")
        for v, rows in (("old", old), ("new", new))
    }
    out["median_wall_random"] = walls
    if args.landscape:
        cells, data = landscape_cells()
        if args.old != "v1":
            raise SystemExit("--landscape compares with the stored v1 episodes: --old v1")
        part, parts = map(int, args.landscape_part.split("/"))
        if part == 0:  # once, in the first part
            replay = [landscape_episode(cells[i], args.old) for i in (0, 100, 230)]
            identical = [r["reward"] == cells[i]["reward"] for r, i in zip(replay, (0, 100, 230),
                         strict=True)]  # fmt: skip
            out["landscape_replay_identical"] = identical
            print(f"landscape: 3 stored v1 cells re-run bit for bit: {identical}")
        chosen = [i for i in range(len(cells)) if i % parts == part]
        old_l = [stored_outcome(cells[i]) for i in chosen]
        new_l = []
        partial = ROOT / "bench" / "results" / f"{args.name}.landscape.partial.json"
        for i in chosen:
            new_l.append(landscape_episode(cells[i], args.new))
            new_l[-1]["index"] = old_l[len(new_l) - 1]["index"] = i
            partial.write_text(
                json.dumps({"old": old_l[: len(new_l)], "new": new_l}, default=float)
            )
            if i % 50 == 49:
                print(f"{i + 1} landscape cells, {time.perf_counter() - began:.0f} s", flush=True)
        out["landscape"] = {"old": old_l, "new": new_l}
        summary = {
            "old": landscape_summary(old_l, data["grid"], data["fine_grid"]),
            "new": landscape_summary(new_l, data["grid"], data["fine_grid"]),
        }
        out["landscape_summary"] = summary
        if parts > 1:
            raise SystemExit("a landscape part: join the parts with --combine")
        checks["landscape"] = compare(old_l, new_l) + landscape_checks(
            summary["old"], summary["new"]
        )
        if old:
            checks["all"] = compare(old + old_l, new + new_l)
    out["checks"] = checks
    out["passed"] = all(r["passed"] for rows in checks.values() for r in rows)
    out["wall_seconds"] = time.perf_counter() - began
    out["load_end"] = os.getloadavg()
    report_checks(out, len(old), args.name)
    return 0 if out["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
