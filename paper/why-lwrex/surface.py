"""Where each model puts J's best pour_x, against the true ridge (offline, no simulation).

For every Model-1 test episode of fig7's Grad/Full (20 trials × 10), at the episode's
observed x1 and executed pour_z, J at x1 is evaluated over pour_x ∈ [0.2, 1.2] m (21
points, 0.05 m apart) by the four model variants of ``mechanism.py`` (the improvement on
or off × the pushed episodes kept or removed). Recorded: the pour_x of J's maximum minus
the true landscape's ridge (paper/why-st5, A: best pour_x = −0.217 + 1.03 rcv_x), and
J's range over the slice. The planner searched pour_x and pour_z jointly; this slice
holds pour_z at the value it chose.

    python paper/why-lwrex/surface.py            # 20 trials: surface.json (~4 CPU-min)
    python paper/why-lwrex/surface.py --quick    # 2 trials: surface-quick.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import filtered
import mechanism
import numpy as np

from tddp.experiments import paired_difference

HERE = Path(__file__).resolve().parent
GRID = np.linspace(0.2, 1.2, 21)
RIDGE = (-0.217, 1.03)  # paper/why-st5: best pour_x = −0.217 + 1.03 rcv_x (m)


def trial_rows(trial: int, scratch: Path) -> list[dict]:
    result = json.loads(
        (filtered.FIG7 / "trials" / "Grad-Full" / str(trial) / "result.json").read_text()
    )
    base = result["configuration"]["task"]
    source = filtered.model_database(trial, "Model-1", scratch)
    clean = scratch / f"trial-{trial}" / "Model-1-clean.sqlite"
    if not clean.exists():
        filtered.without_pushes(source, clean)
    tasks = {}
    for suffix, database in (("", source), ("_clean", clean)):
        for name, on in (("full", True), ("nolwrex", False)):
            tasks[name + suffix] = mechanism.built(mechanism.with_expectation(base, on), database)
    rows = []
    for episode in mechanism.episodes_of("Grad/Full", trial, 0, scratch):
        x1 = np.array(episode["x1"])
        ridge = RIDGE[0] + RIDGE[1] * x1[0]
        row = {"trial": trial, "index": episode["index"], "x1": episode["x1"], "ridge": ridge}
        for variant, task in tasks.items():
            j = np.array(
                [
                    task.evaluate("x1", x1, {"x1": {"pour_x": p, "pour_z": episode["a1"][1]}}).value
                    for p in GRID
                ]
            )
            row[variant] = {
                "J": j.tolist(),
                "best_offset": float(GRID[int(np.argmax(j))] - ridge),
                "range": float(j.max() - j.min()),
            }
        rows.append(row)
    return rows


def summary(rows: list[dict]) -> dict:
    trials = sorted({r["trial"] for r in rows})

    def per_trial(variant, key):
        return np.array(
            [np.mean([r[variant][key] for r in rows if r["trial"] == t]) for t in trials]
        )

    out = {}
    for variant in mechanism.VARIANTS:
        offsets = [r[variant]["best_offset"] for r in rows]
        out[variant] = {
            "best_offset_median": float(np.median(offsets)),
            "best_offset_quartiles": np.percentile(offsets, [25, 75]).tolist(),
            "best_offset_mean": float(np.mean(offsets)),
            "short_by_more_than_0.15": float(np.mean(np.array(offsets) < -0.15)),
            "range_median": float(np.median([r[variant]["range"] for r in rows])),
        }
    for label, (a, b) in {
        "kept": ("full", "nolwrex"),
        "clean": ("full_clean", "nolwrex_clean"),
    }.items():
        for key in ("best_offset", "range"):
            d = paired_difference(per_trial(a, key), per_trial(b, key))
            out[f"{label}: {key} on − off"] = {
                "mean": d.mean,
                "low": d.low,
                "high": d.high,
                "wins": d.wins,
                "losses": d.losses,
            }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 trials")
    args = parser.parse_args(argv)
    began = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for trial in range(2 if args.quick else 20):
            rows.extend(trial_rows(trial, Path(scratch)))
            print(f"trial {trial} done", flush=True)
    out = {
        "revision": mechanism.revision(),
        "command": " ".join(["python", *sys.argv]),
        "grid": GRID.tolist(),
        "summary": summary(rows),
        "episodes": rows,
        "seconds": time.perf_counter() - began,
    }
    path = HERE / ("surface-quick.json" if args.quick else "surface.json")
    path.write_text(json.dumps(out, separators=(",", ":")))
    print(json.dumps(out["summary"], indent=1))
    print(f"wrote {path} ({out['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
