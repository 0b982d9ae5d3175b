"""Wall time of one pouring episode (tddp-pouring), over 20 seeds.

    python bench/pouring.py [--seeds 20] [--material bouncy] [--receiver default]

Each seed draws its actions (h_g, pour_x_rel, pour_z) uniformly within the action bounds
and runs reset -> grasp -> pour without recording the per-tick history (as the tddp
environment does). Reports the median, min and max wall time per episode, simulated time
/ wall time, and the split between mj_step (physics) and everything else (Python: the
state machine, per-tick sensing, dm_control's step wrapper). Target: <= 1.5 s per episode.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _table import report  # noqa: E402
from tddp_pouring import ACTION_BOUNDS, PouringEpisode  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--material", default="bouncy")
    parser.add_argument("--receiver", default="default")
    args = parser.parse_args()

    start = time.perf_counter()
    episode = PouringEpisode(material=args.material, receiver=args.receiver, record=False)
    build = time.perf_counter() - start
    bounds = np.concatenate([ACTION_BOUNDS["x0"], ACTION_BOUNDS["x1"]])
    rows, walls, physics, sims = [], [], [], []
    for seed in range(args.seeds):
        h_g, pour_x, pour_z = np.random.default_rng(seed).uniform(bounds[:, 0], bounds[:, 1])
        start = time.perf_counter()
        episode.reset(seed)
        episode.grasp(h_g)
        x = episode.pour(pour_x, pour_z)
        wall = time.perf_counter() - start
        phys = episode.physics.step_seconds
        sim = float(episode.physics.data.time)
        walls.append(wall)
        physics.append(phys)
        sims.append(sim)
        rows.append(
            [
                seed,
                round(h_g, 3),
                round(pour_x, 3),
                round(pour_z, 3),
                episode._end_reason,
                round(float(x["x4"][0]), 4),
                round(float(x["x4"][1]), 4),
                sim,
                wall,
                phys,
                wall - phys,
                sim / wall,
            ]
        )
    walls, physics, sims = map(np.array, (walls, physics, sims))
    for name, f in (("median", np.median), ("min", np.min), ("max", np.max)):
        rows.append(
            [
                name,
                "",
                "",
                "",
                "",
                "",
                "",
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
        "pour_x_rel",
        "pour_z",
        "end",
        "a_rcv",
        "-a_spill",
        "sim s",
        "wall s",
        "physics s",
        "python s",
        "sim/wall",
    ]
    summary = {
        "build_seconds": build,
        "median_wall": float(np.median(walls)),
        "min_wall": float(walls.min()),
        "max_wall": float(walls.max()),
        "sim_per_wall": float(sims.sum() / walls.sum()),
        "physics_fraction": float(physics.sum() / walls.sum()),
        "target_wall": 1.5,
    }
    report("pouring", columns, rows, extra={"summary": summary})
    print(
        f"scene build {build:.2f} s; median {summary['median_wall']:.2f} s per episode "
        f"(min {summary['min_wall']:.2f}, max {summary['max_wall']:.2f}); sim/wall "
        f"{summary['sim_per_wall']:.1f}; physics {100 * summary['physics_fraction']:.0f} % "
        f"of wall; target <= 1.5 s: {'met' if walls.max() <= 1.5 else 'NOT met by the max'}"
    )


if __name__ == "__main__":
    main()
