"""What the Fig. 9 learners saw: their executed (rcv_x, pour_x), the true window, failures.

Reads the 10 trials × 100 episodes of St5, St4 and St3 in ``paper/fig9`` (each trial's
``db.sqlite.gz``) and the true landscape of ``landscape.json`` (run ``landscape.py``
first). For every episode: the receiver's x at x1, the executed ``pour_x``, the reward,
and whether (rcv_x, pour_x) lies inside the true window (the landscape's mean reward,
interpolated bilinearly on its grid, above 0 or above 0.3). For St5's failing episodes
(reward < 0) the cause, from the recorded x2, x3 and x4 (``measures.failure_cause``).

    python paper/why-st5/learners.py       # writes learners.json, learners.png/.svg

No simulation; a few seconds.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import measures  # noqa: E402
import numpy as np  # noqa: E402
from landscape import FIG9, HERE, revision, save  # noqa: E402

import tddp  # noqa: E402
from tddp.experiments import paired_difference, wilson  # noqa: E402

CONDITIONS = ("St5", "St4", "St3")
BLOCKS = ((0, 10), (10, 30), (30, 60), (60, 100))  # episode index ranges (0-based, end excl.)


def episodes_of(condition: str, scratch: Path) -> list[dict]:
    rows = []
    folder = FIG9 / f"{condition}-Sum-Grad"
    for trial in sorted(folder.iterdir(), key=lambda p: int(p.name)):
        path = measures.unpacked(trial / "db.sqlite.gz", scratch / f"{condition}-{trial.name}")
        with tddp.Database(path, readonly=True) as db:
            for row in db.episodes():
                obs = db.observations(row.id)
                entry = {
                    "trial": int(trial.name),
                    "index": row.index,
                    "status": row.status,
                    "reward": row.total_reward,
                    "rcv_x": float(obs["x1"].state[0]),
                    "rcv_y": float(obs["x1"].state[1]),
                    "h_g": float(obs["x0"].action[0]),
                    "pour_x": float(obs["x1"].action[0]),
                    "pour_z": float(obs["x1"].action[1]),
                }
                if condition == "St5":
                    entry["cause"] = measures.failure_cause(obs["x2"].state, obs["x4"].state)
                    entry["side"] = measures.stream_side(obs["x3"].state)
                    entry["received"] = measures.balls(obs["x4"].state[0])
                    entry["spilled"] = measures.balls(obs["x4"].state[1])
                if condition in ("St5", "St4"):
                    x2 = obs["x2"].state
                    entry["moved"] = float(np.hypot(np.tan(x2[0]), np.tan(x2[1])))
                rows.append(entry)
    return rows


def interval(values) -> dict:
    """Mean over trials with a percentile-bootstrap 95 % interval."""
    d = paired_difference(values, np.zeros(len(values)))
    return {"mean": d.mean, "low": d.low, "high": d.high, "n": d.count}


def rate(k: int, n: int) -> dict:
    low, high = wilson(k, n)
    return {"k": k, "n": n, "rate": k / n, "low": low, "high": high}


def analyse(rows: list[dict], landscape: dict) -> dict:
    grid = landscape["grid"]
    table = np.array(
        [
            [e["mean"][j] for j in range(len(grid["pour_x"]))]
            for e in landscape["summary"]["per_rcv_x"]
        ]
    )
    rcv = [e["rcv_x"] for e in landscape["summary"]["per_rcv_x"]]
    line = landscape["summary"]["best_line"]
    values = measures.grid_value(rcv, grid["pour_x"], table, [r["rcv_x"] for r in rows],
                                 [r["pour_x"] for r in rows])  # fmt: skip
    for r, v in zip(rows, values, strict=True):
        r["true_reward"] = float(v)
        r["offset"] = r["pour_x"] - (line["intercept"] + line["slope"] * r["rcv_x"])
    trials = sorted({r["trial"] for r in rows})
    out: dict = {"blocks": {}}
    for low, high in BLOCKS:
        block = [r for r in rows if low <= r["index"] < high and r["reward"] is not None]
        name = f"{low + 1}-{high}"

        def per_trial(f, block=block):
            return [np.mean([f(r) for r in block if r["trial"] == t]) for t in trials]

        out["blocks"][name] = {
            "inside_positive": interval(per_trial(lambda r: r["true_reward"] > 0)),
            "inside_0.3": interval(per_trial(lambda r: r["true_reward"] > 0.3)),
            "abs_offset": interval(per_trial(lambda r: abs(r["offset"]))),
            "offset": interval(per_trial(lambda r: r["offset"])),
            "reward": interval(per_trial(lambda r: r["reward"])),
        }
    done = [r for r in rows if r["reward"] is not None]
    inside = [r for r in done if r["true_reward"] > 0]
    outside = [r for r in done if r["true_reward"] <= 0]
    out["success_inside"] = rate(sum(r["reward"] > 0 for r in inside), max(len(inside), 1))
    out["success_outside"] = rate(sum(r["reward"] > 0 for r in outside), max(len(outside), 1))
    out["failed_episodes"] = sum(r["status"] != "done" for r in rows)
    if "moved" in rows[0]:
        pushed = [r for r in done if r["moved"] > measures.PUSH_LIMIT]
        out["pushed"] = rate(len(pushed), len(done))
        low_grasp = [r for r in pushed if r["h_g"] < 0.15]
        out["pushed_low_grasp"] = {"k": len(low_grasp), "of": len(pushed)}
    if "cause" in rows[0]:
        failing = [r for r in done if r["reward"] < 0]
        causes = Counter(r["cause"] or "other" for r in failing)
        out["failing"] = len(failing)
        out["causes"] = {c: rate(causes.get(c, 0), len(failing)) for c in
                         (*measures.FAILURE_CAUSES, "other")}  # fmt: skip
        last = [r for r in failing if r["index"] >= 90]
        causes_last = Counter(r["cause"] or "other" for r in last)
        out["causes_last10"] = {c: rate(causes_last.get(c, 0), max(len(last), 1)) for c in
                                (*measures.FAILURE_CAUSES, "other")}  # fmt: skip
        sides = Counter((r["cause"], r["side"]) for r in failing if r["cause"] in
                        ("missed", "spilled"))  # fmt: skip
        out["stream_side"] = {f"{c} {s}": n for (c, s), n in sorted(sides.items())}
    return out


def figure(all_rows: dict, landscape: dict, path: Path) -> None:
    grid = landscape["grid"]
    per = landscape["summary"]["per_rcv_x"]
    rcv = np.array([e["rcv_x"] for e in per])
    table = np.array([e["mean"] for e in per])
    line = landscape["summary"]["best_line"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), sharey=True, layout="constrained")
    norm = plt.Normalize(-0.2, 0.4)
    for axis, condition in zip(axes, CONDITIONS, strict=True):
        rows = [r for r in all_rows[condition] if r["reward"] is not None]
        contour = axis.contour(rcv, grid["pour_x"], table.T, levels=[0.0, 0.3],
                               colors=["black", "red"], linewidths=[1.0, 1.4])  # fmt: skip
        axis.clabel(contour, fmt={0.0: "true 0", 0.3: "true 0.3"}, fontsize="x-small")
        xs = np.linspace(0.5, 0.9, 2)
        axis.plot(xs, line["intercept"] + line["slope"] * xs, "k--", lw=0.8,
                  label="true best pour_x (line fit)")  # fmt: skip
        points = axis.scatter([r["rcv_x"] for r in rows], [r["pour_x"] for r in rows],
                              c=[r["reward"] for r in rows], cmap="viridis", norm=norm, s=9,
                              edgecolors="none")  # fmt: skip
        axis.set_title(f"{condition}: {len(rows)} episodes (10 trials × 100)", fontsize="medium")
        axis.set_xlabel("receiver x at x1, rcv_x [m]")
        axis.set_xlim(0.49, 0.91)
        axis.set_ylim(0.2, 1.2)
    axes[0].set_ylabel("executed pouring x, pour_x [m]")
    axes[0].legend(loc="upper left", fontsize="x-small")
    fig.colorbar(points, ax=axes, label="episode reward (one scale; clipped to [-0.2, 0.4])")
    fig.suptitle(
        "Executed (rcv_x, pour_x) of the Fig. 9 re-run, with the true landscape's 0 and 0.3 "
        f"contours (h_g {landscape['fixed']['h_g']} m, pour_z {landscape['fixed']['pour_z']} m)",
        fontsize="medium",
    )
    for suffix in (".png", ".svg"):
        fig.savefig(path.with_suffix(suffix), dpi=120)
    plt.close(fig)


def main() -> int:
    began = time.perf_counter()
    landscape = json.loads((HERE / "landscape.json").read_text())
    with tempfile.TemporaryDirectory() as scratch:
        rows = {c: episodes_of(c, Path(scratch)) for c in CONDITIONS}
    results = {c: analyse(rows[c], landscape) for c in CONDITIONS}
    figure(rows, landscape, HERE / "learners")
    data = {
        "revision": revision(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "landscape_revision": landscape["revision"],
        "results": results,
        "episodes": rows,
        "wall_seconds": time.perf_counter() - began,
    }
    save(HERE / "learners.json", data, indent=None)
    print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
