"""The true St5 reward landscape over the receiver's x and the absolute pouring x.

Runs the pouring plugin's episodes (``tddp_pouring.PouringEpisode``: reset, grasp, pour;
the same scene the ``pouring`` environment runs) with chosen actions on a grid of
receiver positions ``rcv_x`` and pouring positions ``pour_x``; the grasp height ``h_g``
and the pouring height ``pour_z`` are held at the medians of the St5 episodes of
``paper/fig9`` that scored above 0.3. The reward is the St5 task's own (its stage
rewards at x2 and x4, from ``tasks/pouring/st5.yaml``).

The receiver's position is the only randomness of an episode's physics (the seed draws it
from the start range; a fixed range fixes it), so each cell is repeated at two receiver
y positions rather than two seeds. A coarse pass covers pour_x's whole bounds; a fine pass
(0.02 m steps) around the coarse optimum at the middle receiver x measures the window's
width more exactly. Two checks run first, recorded under ``checks`` in the JSON: a
recorded St5 episode re-run from its seed and actions (its states and reward should come
back bit for bit), and one cell run with two seeds (the outcome should be the same).

    python paper/why-st5/landscape.py            # 253 episodes, writes landscape.json
    python paper/why-st5/landscape.py --quick    # a 9-episode smoke run (landscape-quick.json)

The JSON is rewritten after every episode, and a run started again skips the episodes it
already holds (same grid and fixed actions).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import measures
import numpy as np
import tddp_pouring

import tddp

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FIG9 = HERE.parent / "fig9" / "trials"
TASK = ROOT / "tasks" / "pouring" / "st5.yaml"
RCV_X = np.linspace(0.5, 0.9, 7)  # the start range of the receiver's x
POUR_X = np.linspace(0.2, 1.2, 15)  # pour_x's action bounds
RCV_Y = (-0.05, 0.05)  # the two halves of the start range [-0.1, 0.1]
# the fine pass: 20 pour_x from 0.16 m below the coarse optimum to 0.22 m above it
FINE_STEP, FINE_BELOW, FINE_ABOVE = 0.02, 0.16, 0.22
SEED = 0


def revision() -> str:
    out = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    )
    return out.stdout.strip() or "unknown"


def st5_episodes(directory: Path) -> list[dict]:
    """Every done St5 episode of paper/fig9: trial, index, seed, reward, states, actions."""
    rows = []
    for trial in sorted((FIG9 / "St5-Sum-Grad").iterdir(), key=lambda p: int(p.name)):
        path = measures.unpacked(trial / "db.sqlite.gz", Path(directory) / f"St5-{trial.name}")
        with tddp.Database(path, readonly=True) as db:
            for row in db.episodes("done"):
                obs = db.observations(row.id)
                rows.append(
                    {
                        "trial": int(trial.name),
                        "index": row.index,
                        "seed": row.seed,
                        "reward": row.total_reward,
                        "states": {s: o.state.tolist() for s, o in obs.items()},
                        "actions": {
                            s: o.action.tolist() for s, o in obs.items() if o.action is not None
                        },
                    }
                )
    return rows


class Runner:
    """St5 episodes with chosen actions: the plugin's episode, the task's rewards."""

    def __init__(self):
        self.task = tddp.load_task(TASK)
        self.rewards = {
            s: self.task.graph.stages[s].reward
            for s in self.task.stages
            if self.task.graph.stages[s].reward is not None
        }

    def run(self, seed, h_g, pour_x, pour_z, rcv=None) -> dict:
        """One episode; ``rcv = (x, y)`` fixes the receiver, else the seed draws it."""
        options = {} if rcv is None else {
            "receiver_x_range": (rcv[0], rcv[0]), "receiver_y_range": (rcv[1], rcv[1])
        }  # fmt: skip
        episode = tddp_pouring.PouringEpisode(record=False, **options)
        began = time.perf_counter()
        states = episode.reset(seed)
        states |= episode.grasp(h_g)
        states |= episode.pour(pour_x, pour_z)
        result = episode.result()
        stage_rewards = {
            s: float(np.asarray(r.value(states[s][None]), float).reshape(-1)[0])
            for s, r in self.rewards.items()
        }
        return {
            "seed": int(seed),
            "rcv_x": float(states["x0"][0]),
            "rcv_y": float(states["x0"][1]),
            "h_g": float(h_g),
            "pour_x": float(pour_x),
            "pour_z": float(pour_z),
            "states": {s: v.tolist() for s, v in states.items()},
            "stage_rewards": stage_rewards,
            "reward": sum(stage_rewards.values()),
            "end_reason": result.end_reason,
            "counts": result.counts,
            "sim_time": result.sim_time,
            "wall_time": time.perf_counter() - began,
        }


def fixed_actions(episodes: list[dict], threshold: float = 0.3) -> dict:
    """h_g and pour_z: medians over the St5 episodes above ``threshold``, to 0.01."""
    good = [e for e in episodes if e["reward"] > threshold]
    h_g = float(np.median([e["actions"]["x0"][0] for e in good]))
    pour_z = float(np.median([e["actions"]["x1"][1] for e in good]))
    return {
        "h_g": round(h_g, 2),
        "pour_z": round(pour_z, 2),
        "from": f"medians over the {len(good)} of {len(episodes)} St5 episodes of "
        f"paper/fig9 (10 trials x 100) with reward > {threshold}: "
        f"h_g {h_g:.4f}, pour_z {pour_z:.4f}",
    }


def summarise(cells: list[dict], rcv_grid, pour_grid) -> dict:
    """Per rcv_x: the mean reward over the y repetitions per pour_x, its best pour_x and the
    windows above 0 and above 0.3; and a line through the best pour_x over rcv_x."""
    per_rcv = []
    for x in rcv_grid:
        mean = []
        for p in pour_grid:
            rewards = [c["reward"] for c in cells if c["grid_rcv_x"] == x and c["pour_x"] == p]
            mean.append(float(np.mean(rewards)) if rewards else float("nan"))
        mean = np.array(mean)
        if not np.all(np.isfinite(mean)):
            continue
        entry = {"rcv_x": float(x), "pour_x": list(map(float, pour_grid)), "mean": mean.tolist()}
        entry["best_pour_x"] = measures.best_x(pour_grid, mean)
        entry["best_reward"] = float(mean.max())
        for name, level in (("positive", 0.0), ("above_0.3", 0.3)):
            intervals = measures.window(pour_grid, mean, level)
            entry[f"window_{name}"] = intervals
            entry[f"width_{name}"] = measures.width(intervals)
            # the longest single interval
            entry[f"main_width_{name}"] = max((b - a for a, b in intervals), default=0.0)
        per_rcv.append(entry)
    out = {"per_rcv_x": per_rcv}
    if len(per_rcv) >= 3:
        xs = [e["rcv_x"] for e in per_rcv]
        out["best_line"] = measures.line_fit(xs, [e["best_pour_x"] for e in per_rcv])
    return out


def sides(cells: list[dict], short: float = -0.35, past: float = 0.1) -> dict:
    """What happens on either side of the window: of the cells with pour_x − rcv_x below
    ``short``, how many had the flow centre short of the receiver at x3; of those above
    ``past``, how many had pushed the receiver more than 1 cm by x2, and their median x2
    reward."""
    low = [c for c in cells if c["pour_x"] - c["grid_rcv_x"] < short]
    high = [c for c in cells if c["pour_x"] - c["grid_rcv_x"] > past]
    return {
        "short_of": short,
        "cells_short": len(low),
        "flow_short": sum(measures.stream_side(c["states"]["x3"]) == "short" for c in low),
        "past": past,
        "cells_past": len(high),
        "pushed_past": sum(
            measures.displacement(c["states"]["x2"]) > measures.PUSH_LIMIT for c in high
        ),
        "median_x2_reward_past": float(np.median([c["stage_rewards"]["x2"] for c in high]))
        if high
        else None,
    }


def figure(data: dict, path: Path) -> None:
    """The mean reward over (rcv_x, pour_x), and the fine pass's reward over pour_x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = data["summary"]["per_rcv_x"]
    rcv = np.array([e["rcv_x"] for e in per])
    pour = np.array(data["grid"]["pour_x"])
    table = np.array([e["mean"] for e in per])
    fine = data.get("fine") or []
    fig, axes = plt.subplots(
        1, 2 if fine else 1, figsize=(12 if fine else 6.5, 4.8), squeeze=False,
        layout="constrained",
    )  # fmt: skip
    axis = axes[0, 0]
    edges = lambda v: np.concatenate([[v[0] - (v[1] - v[0]) / 2], (v[1:] + v[:-1]) / 2,  # noqa: E731
                                      [v[-1] + (v[-1] - v[-2]) / 2]])  # fmt: skip
    mesh = axis.pcolormesh(edges(rcv), edges(pour), table.T, cmap="viridis", vmin=-0.2, vmax=0.4)
    axis.contour(rcv, pour, table.T, levels=[0.0, 0.3], colors=["black", "red"], linewidths=1)
    axis.plot(rcv, [e["best_pour_x"] for e in per], "w^", ms=6, label="best pour_x on the grid")
    if "best_line" in data["summary"]:
        line = data["summary"]["best_line"]
        label = f"line fit: slope {line['slope']:.2f} ± {line['slope_se']:.2f}"
        axis.plot(rcv, line["intercept"] + line["slope"] * rcv, "w--", lw=1, label=label)
    axis.set_xlabel("receiver x, rcv_x [m]")
    axis.set_ylabel("pouring x, pour_x [m]")
    axis.set_title("mean reward over rcv_y = ±0.05 m (contours: 0 black, 0.3 red)",
                   fontsize="medium")  # fmt: skip
    axis.legend(loc="upper left", fontsize="x-small")
    fig.colorbar(mesh, ax=axis, label="St5 reward (clipped to [-0.2, 0.4])")
    if fine:
        axis = axes[0, 1]
        for y, marker in zip(data["grid"]["rcv_y"], "ov", strict=False):
            rows = sorted((c for c in fine if c["grid_rcv_y"] == y), key=lambda c: c["pour_x"])
            axis.plot([c["pour_x"] for c in rows], [c["reward"] for c in rows], marker,
                      ms=4, label=f"rcv_y {y:+.2f} m")  # fmt: skip
        summary = data["fine_summary"]["per_rcv_x"][0]
        axis.plot(summary["pour_x"], summary["mean"], "k-", lw=1, label="mean")
        for level in (0.0, 0.3):
            axis.axhline(level, color="grey", lw=0.6, ls=":")
        axis.set_xlabel("pouring x, pour_x [m]")
        axis.set_ylabel("St5 reward")
        axis.set_title(f"fine pass at rcv_x {data['fine_grid']['rcv_x']:.3f} m (0.02 m steps)",
                       fontsize="medium")  # fmt: skip
        axis.legend(fontsize="x-small")
    fixed = data["fixed"]
    fig.suptitle(f"True St5 reward landscape: h_g {fixed['h_g']} m, pour_z {fixed['pour_z']} m",
                 fontsize="medium")  # fmt: skip
    for suffix in (".png", ".svg"):
        fig.savefig(path.with_suffix(suffix), dpi=120)
    plt.close(fig)


def save(path: Path, data: dict, indent: int | None = 1) -> None:
    """Write ``data`` as JSON through a temporary file, so a killed run leaves the old file."""
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(data, indent=indent))
    os.replace(temporary, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="a smoke run: the two checks and 6 cells, 9 episodes"
    )
    parser.add_argument("--out", type=Path, default=None, help="JSON path (default in this folder)")
    args = parser.parse_args(argv)
    out = args.out or HERE / ("landscape-quick.json" if args.quick else "landscape.json")
    rcv_grid = RCV_X[[0, -1]] if args.quick else RCV_X
    pour_grid = POUR_X[[3, 5, 7]] if args.quick else POUR_X
    rcv_y = RCV_Y[:1] if args.quick else RCV_Y
    began = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        recorded = st5_episodes(Path(scratch))
    fixed = fixed_actions(recorded)
    data = json.loads(out.read_text()) if out.exists() else {}
    if data.get("fixed") != fixed or data.get("grid", {}).get("rcv_x") != list(rcv_grid):
        data = {}  # another grid or other fixed actions: start again
    data.setdefault("revision", revision())  # where the episodes were run
    data.update(
        summarised_at=revision(),
        command=" ".join([Path(sys.executable).name, *sys.argv]),
        fixed=fixed,
        grid={
            "rcv_x": list(map(float, rcv_grid)),
            "pour_x": list(map(float, pour_grid)),
            "rcv_y": list(rcv_y),
        },  # fmt: skip
        seed=SEED,
    )
    data.setdefault("checks", {})
    data.setdefault("cells", [])
    data.setdefault("fine", [])
    runner = Runner()
    previous_wall = data.get("wall_seconds", 0.0)

    def progress(what: str, row: dict) -> None:
        print(
            f"{what}: rcv ({row['rcv_x']:.3f}, {row['rcv_y']:+.3f}) pour_x {row['pour_x']:.3f} "
            f"-> {row['reward']:+.4f} {row['end_reason']} ({row['wall_time']:.1f} s)",
            flush=True,
        )

    # check 1: a recorded episode (the best of St5 trial 0) re-run bit for bit
    if "replay" not in data["checks"]:
        trial0 = [e for e in recorded if e["trial"] == 0]
        best = max(trial0, key=lambda e: e["reward"])
        row = runner.run(best["seed"], best["actions"]["x0"][0], *best["actions"]["x1"])
        data["checks"]["replay"] = {
            "trial": 0,
            "index": best["index"],
            "recorded_reward": best["reward"],
            "rerun_reward": row["reward"],
            "identical_states": all(row["states"][s] == best["states"][s] for s in best["states"]),
        }
        progress("replay", row)
        save(out, data)
    # check 2: one cell, two seeds: the seed changes nothing but the flow filter's draws
    if "seeds" not in data["checks"]:
        rcv = (float(np.median(rcv_grid)), 0.0)
        pour_x = rcv[0] - 0.17
        a, b = (runner.run(s, fixed["h_g"], pour_x, fixed["pour_z"], rcv) for s in (SEED, 1))
        data["checks"]["seeds"] = {
            "rcv": rcv,
            "pour_x": pour_x,
            "rewards": [a["reward"], b["reward"]],
            "identical": {s: a["states"][s] == b["states"][s] for s in a["states"]},
        }
        progress("seed check", a)
        progress("seed check", b)
        save(out, data)

    def sweep(key: str, points) -> None:
        done = {(c["grid_rcv_x"], c["pour_x"], c["grid_rcv_y"]) for c in data[key]}
        for x, p, y in points:
            if (x, p, y) in done:
                continue
            row = runner.run(SEED, fixed["h_g"], p, fixed["pour_z"], (x, y))
            row.update(grid_rcv_x=x, grid_rcv_y=y, pour_x=p)
            data[key].append(row)
            data["wall_seconds"] = previous_wall + time.perf_counter() - began
            save(out, data)
            progress(key, row)

    sweep("cells", [(float(x), float(p), y) for x in rcv_grid for p in pour_grid for y in rcv_y])
    data["summary"] = summarise(data["cells"], rcv_grid, pour_grid)
    data["summary"]["sides"] = sides(data["cells"])
    if not args.quick:
        middle = float(rcv_grid[len(rcv_grid) // 2])
        centre = next(e for e in data["summary"]["per_rcv_x"] if e["rcv_x"] == middle)
        centre = centre["best_pour_x"]
        fine = np.round(centre + np.arange(-FINE_BELOW, FINE_ABOVE + 1e-9, FINE_STEP), 4)
        fine = [float(p) for p in fine if 0.2 <= p <= 1.2]
        data["fine_grid"] = {"rcv_x": middle, "pour_x": fine}
        sweep("fine", [(middle, p, y) for p in fine for y in rcv_y])
        data["fine_summary"] = summarise(data["fine"], [middle], fine)
    data["wall_seconds"] = previous_wall + time.perf_counter() - began
    save(out, data)
    figure(data, out.with_suffix(""))
    print(json.dumps(data["summary"].get("best_line", {}), indent=1))
    for e in data["summary"]["per_rcv_x"]:
        print(
            f"rcv_x {e['rcv_x']:.3f}: best pour_x {e['best_pour_x']:.3f} "
            f"({e['best_reward']:+.3f}); "
            f"width > 0: {e['width_positive']:.3f} m (longest {e['main_width_positive']:.3f}),"
            f" > 0.3: {e['width_above_0.3']:.3f} m ({e['main_width_above_0.3']:.3f})"
        )
    print(f"wrote {out} ({data['wall_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
