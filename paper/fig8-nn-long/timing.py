"""Planning time and episode time over the episodes of fig8-nn-long, per condition.

Reads the collection's result.json files (every trial's ``plan_seconds``, the planner's
own time in an episode, and ``seconds``, the episode's wall time: simulation, planning
and the models' update) for trials 0 … k − 1, k the number of trials complete in every
condition (the experiment's stopping rule, paper/README.md), or the trials given.
Writes ``timing.json`` (per condition: the mean over trials of each window of
``--width`` episodes, ± SE; and each trial's growth, the mean over the last window of
100 episodes divided by the mean over the first) and ``timing.png``/``.svg`` next to
this script. All conditions ran interleaved in one run on one machine, so their times
compare with each other; they are not timings of a quiet machine.

    python paper/fig8-nn-long/timing.py               # trials complete in every condition
    python paper/fig8-nn-long/timing.py --trials 5    # trials 0-4

No simulation; a second.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tddp.experiments import mean_se, paired_difference  # noqa: E402

HERE = Path(__file__).resolve().parent
CONDITIONS = {"LWR": "LWR", "NN": "NN", "NN/E5": "NN-E5"}  # name: folder
KEYS = ("plan_seconds", "seconds")


def complete_trials(root: Path, folders: list[str]) -> int:
    """k: trials 0 … k − 1 have a result.json in every one of ``folders``."""
    k = 0
    while all((root / "trials" / f / str(k) / "result.json").is_file() for f in folders):
        k += 1
    return k


def window_means(series: list[list[float]], width: int) -> list[dict]:
    """Per window of ``width`` episodes: each trial's mean, then mean ± SE over trials.

    ``series[t][i]`` is trial t's value in episode i; every trial has the same length.
    """
    if width < 1:
        raise ValueError(f"window width must be at least 1, got {width}")
    lengths = {len(s) for s in series}
    if len(lengths) != 1:
        raise ValueError(f"trials of different lengths: {sorted(lengths)}")
    (length,) = lengths
    rows = []
    for first in range(0, length, width):
        per_trial = [float(np.mean(s[first : first + width])) for s in series]
        mean, se = mean_se(per_trial) if len(per_trial) > 1 else (per_trial[0], math.nan)
        rows.append(
            {"first": first + 1, "last": min(first + width, length), "mean": mean, "se": se}
        )
    return rows


def growth(series: list[list[float]], width: int = 100) -> dict:
    """Each trial's mean over its last ``width`` episodes / over its first; their mean
    and the bootstrap 95 % interval of (ratio − 1), i.e. of the relative growth."""
    first = [float(np.mean(s[:width])) for s in series]
    last = [float(np.mean(s[-width:])) for s in series]
    ratios = [b / a for a, b in zip(first, last, strict=True)]
    diff = paired_difference(ratios, [1.0] * len(ratios))
    return {
        "first": float(np.mean(first)),
        "last": float(np.mean(last)),
        "ratios": ratios,
        "mean": float(np.mean(ratios)),
        "low": 1.0 + diff.low,
        "high": 1.0 + diff.high,
    }


def load(root: Path, folder: str, trials: int) -> dict[str, list[list[float]]]:
    out: dict[str, list[list[float]]] = {key: [] for key in KEYS}
    for trial in range(trials):
        result = json.loads((root / "trials" / folder / str(trial) / "result.json").read_text())
        for key in KEYS:
            out[key].append([float(e[key]) for e in result["episodes"]])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", type=Path, default=HERE, help="the collection")
    parser.add_argument("--trials", type=int, help="trials 0 … N − 1 (default: k)")
    parser.add_argument("--width", type=int, default=10, help="episodes per window")
    args = parser.parse_args(argv)
    k = complete_trials(args.folder, list(CONDITIONS.values()))
    trials = k if args.trials is None else args.trials
    if trials < 2 or trials > k:
        print(f"need 2 … {k} trials complete in every condition, asked for {trials}")
        return 2
    data = {name: load(args.folder, folder, trials) for name, folder in CONDITIONS.items()}
    report = {
        "trials": trials,
        "width": args.width,
        "conditions": {
            name: {
                key: {
                    "windows": window_means(series[key], args.width),
                    "growth": growth(series[key]),
                }
                for key in KEYS
            }
            for name, series in data.items()
        },
    }
    (HERE / "timing.json").write_text(json.dumps(report, indent=1))
    figure, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, key, label in zip(
        axes, KEYS, ("planning time per episode (s)", "episode wall time (s)"), strict=True
    ):
        for name, series in report["conditions"].items():
            rows = series[key]["windows"]
            x = [(r["first"] + r["last"]) / 2 for r in rows]
            mean = np.array([r["mean"] for r in rows])
            se = np.array([r["se"] for r in rows])
            ax.plot(x, mean, label=f"{name} ({trials} trials)")
            ax.fill_between(x, mean - se, mean + se, alpha=0.25)
        ax.set_xlabel("episode")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].legend()
    figure.suptitle(f"fig8-nn-long: mean over trials of windows of {args.width} episodes ± one SE")
    for suffix in ("png", "svg"):
        figure.savefig(HERE / f"timing.{suffix}", dpi=120)
    for name, series in report["conditions"].items():
        for key in KEYS:
            g = series[key]["growth"]
            print(
                f"{name:6} {key:13} first 100: {g['first']:.3f} s  last 100: {g['last']:.3f} s"
                f"  last/first: {g['mean']:.2f} [{g['low']:.2f}, {g['high']:.2f}]"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
