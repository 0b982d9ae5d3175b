"""The learning testbed's benchmark: conditions × seeds × episodes, with and without pushes.

    python bench/learning.py                               # 10 seeds × 60 episodes, all conditions
                                                           # (nn-ensemble5 alone: about an hour)
    python bench/learning.py --seeds 3 --episodes 30 --conditions lwr+gd episode_cma
    python bench/learning.py --seeds 2 --conditions nn-ensemble5 --name learning-nn

The task is ``bench/learning/testbed.yaml`` (a pouring-like chain with a narrow reward
peak and rare pushes; its dynamics and closed-form optimum: ``bench/learning/testbed.py``).
Each condition runs in two variants, ``pushes`` (p = 0.07) and ``clean`` (p = 0), as the
conditions of one tddp experiment (kind ``online``), so the trials run on the experiment
machinery: a local pool of ``--workers`` (default 2), resumed where an interrupted run
stopped, and the folder readable by ``tddp compare`` and ``tddp plot``. Trial t has the
same seed in every condition, so the differences are paired (common random numbers).

A condition is a set of experiment overrides (``CONDITIONS``): a model or planner option
added later is one line there. Reported per condition and variant, over the episodes of
the last third (41–60 of 60): the mean reward as a fraction of the variant's optimum with
a bootstrap 95 % interval over the seeds; the seeds stuck (their mean below a fifth of
the optimum) with a Wilson interval; and the paired difference to ``lwr+gd`` of the same
variant (bootstrap 95 %, in fractions of the optimum); in the JSON also pushes − clean per
condition, paired by seed (the variants share start states and noise). The table is
printed and written with everything measured to ``bench/results/NAME.json``; the trials
stay in ``bench/results/NAME/``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "learning"))

import testbed  # noqa: E402
from _table import report  # noqa: E402

from tddp.experiments import load_experiment, paired_difference, run_experiment  # noqa: E402
from tddp.experiments.statistics import wilson  # noqa: E402

TASK = HERE / "learning" / "testbed.yaml"
DEFAULT = "lwr+gd"
#: name -> experiment overrides (a condition of docs/experiments.md)
CONDITIONS: dict[str, dict] = {
    "lwr+gd": {},
    "lwr-no-expectation": {"models": {"lwr": {"expectation": False}}},
    "lwr-robust": {"models": {"lwr": {"robust": "bisquare"}}},
    "nn-ensemble5": {"models": {"lwr": {"plugin": "nn", "ensemble": 5}}},
    "episode_cma": {"planner": {"plugin": "episode_cma", "policy": "linear"}},
}
#: variant -> the environment's push probability
VARIANTS = {"pushes": 0.07, "clean": 0.0}
NOISE = 0.01  # the environment's default std of n1 and n2
STUCK = 0.2  # a seed is stuck below this fraction of the optimum


def experiment_file(name: str, conditions: list[str], seeds: int, episodes: int, seed: int):
    """The experiment as data: every condition in both variants."""
    merged = {}
    for condition in conditions:
        for variant, pushes in VARIANTS.items():
            overrides = json.loads(json.dumps(CONDITIONS[condition]))
            overrides.setdefault("environment", {})["pushes"] = pushes
            merged[f"{condition}/{variant}"] = overrides
    return {
        "name": name,
        "description": "bench/learning.py: the learning testbed (issue 28, item 4)",
        "task": str(TASK),
        "kind": "online",
        "trials": seeds,
        "seed": seed,
        "online": {"episodes": episodes},
        "conditions": merged,
    }


def rewards_of(directory: Path, condition: str, seeds: int, episodes: int) -> np.ndarray:
    """(seeds, episodes) of total rewards from the trials' result.json (nan: failed)."""
    safe = "".join(c if c.isalnum() or c in "._+-" else "-" for c in condition)
    out = np.full((seeds, episodes), np.nan)
    for trial in range(seeds):
        result = json.loads((directory / "trials" / safe / str(trial) / "result.json").read_text())
        for episode in result["episodes"]:
            if episode["status"] == "done" and episode["index"] < episodes:
                out[trial, episode["index"]] = episode["reward"]
    return out


def summarise(rewards: dict, conditions: list[str], window: tuple[int, int]) -> dict:
    """Per condition/variant: fraction of the optimum, stuck seeds, paired difference."""
    first, last = window
    out = {}
    for variant, pushes in VARIANTS.items():
        best = testbed.optimum(pushes, NOISE)
        scores = {}
        for condition in conditions:
            block = rewards[f"{condition}/{variant}"][:, first - 1 : last]
            # a failed episode scores 0 (the lowest reward of the task)
            scores[condition] = np.nan_to_num(block, nan=0.0).mean(axis=1) / best
        for condition in conditions:
            score = scores[condition]
            mean = paired_difference(score, np.zeros_like(score))
            stuck = int(np.sum(score < STUCK))
            entry = {
                "optimum": best,
                "per_seed": score.tolist(),
                "fraction": [mean.mean, mean.low, mean.high],
                "stuck": [stuck, score.size, *wilson(stuck, score.size)],
                "failed_episodes": int(np.isnan(rewards[f"{condition}/{variant}"]).sum()),
            }
            if condition != DEFAULT and DEFAULT in scores:
                diff = paired_difference(score, scores[DEFAULT])
                entry["minus_default"] = [diff.mean, diff.low, diff.high]
            out[f"{condition}/{variant}"] = entry
    for condition in conditions:  # what the pushes cost: the variants share starts and noise
        pushed, clean = (out[f"{condition}/{v}"]["per_seed"] for v in ("pushes", "clean"))
        diff = paired_difference(pushed, clean)
        out[f"{condition}/pushes"]["minus_clean"] = [diff.mean, diff.low, diff.high]
    return out


def revision() -> str:
    run = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
    )
    return run.stdout.strip()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="trials per condition")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument(
        "--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS)
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="the experiment's root seed")
    parser.add_argument("--name", default="learning", help="bench/results/NAME(.json)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args(argv)
    if args.episodes < 3:
        parser.error("--episodes must be at least 3 (the score is over the last third)")

    folder = args.out / args.name
    folder.mkdir(parents=True, exist_ok=True)
    spec = experiment_file(args.name, args.conditions, args.seeds, args.episodes, args.seed)
    source = folder / "learning-experiment.yaml"
    source.write_text(yaml.safe_dump(spec, sort_keys=False))
    began = time.perf_counter()
    outcome = run_experiment(
        load_experiment(source),
        folder,
        {"plugin": "local", "workers": args.workers},
        plugins=["testbed"],  # on sys.path here and in the spawned workers
        progress=False,
    )
    seconds = time.perf_counter() - began
    if outcome.failed:
        raise SystemExit(
            f"{len(outcome.failed)} trial(s) failed; see {folder}/trials/*/*/error.txt"
        )

    window = (args.episodes - args.episodes // 3 + 1, args.episodes)
    rewards = {
        name: rewards_of(folder, name, args.seeds, args.episodes) for name in spec["conditions"]
    }
    summary = summarise(rewards, args.conditions, window)
    rows = []
    for name, entry in summary.items():
        fraction, stuck = entry["fraction"], entry["stuck"]
        diff = entry.get("minus_default")
        rows.append(
            [
                name,
                f"{fraction[0]:.3f} [{fraction[1]:.3f}, {fraction[2]:.3f}]",
                f"{stuck[0]}/{stuck[1]} [{stuck[2]:.2f}, {stuck[3]:.2f}]",
                "" if diff is None else f"{diff[0]:+.3f} [{diff[1]:+.3f}, {diff[2]:+.3f}]",
            ]
        )
    raw = {
        "revision": revision(),
        "seeds": args.seeds,
        "episodes": args.episodes,
        "window": list(window),
        "conditions": {name: CONDITIONS[name] for name in args.conditions},
        "variants": VARIANTS,
        "stuck_below": STUCK,
        "seconds": seconds,
        "summary": summary,
        "rewards": {name: np.where(np.isnan(r), None, r).tolist() for name, r in rewards.items()},
    }
    columns = [
        "condition/variant",
        f"reward {window[0]}-{window[1]} / optimum [95 %]",
        f"stuck (< {STUCK} of optimum) [Wilson 95 %]",
        f"minus {DEFAULT} [95 %]",
    ]
    if args.out.resolve() == (HERE / "results").resolve():
        report(args.name, columns, rows, raw)
    else:  # elsewhere (the test's temporary folder): the same JSON, less the machine facts
        for row in [columns, *rows]:
            print("  ".join(str(v) for v in row))
        path = args.out / f"{args.name}.json"
        path.write_text(json.dumps({"columns": columns, "rows": rows, **raw}, indent=2))
    pushed, clean = testbed.optimum(VARIANTS["pushes"], NOISE), testbed.optimum(0.0, NOISE)
    print(
        f"{args.seeds} seeds × {args.episodes} episodes; optimum {pushed:.4f} (pushes), "
        f"{clean:.4f} (clean); {seconds:.0f} s"
    )


if __name__ == "__main__":
    main()
