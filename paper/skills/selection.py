"""The skill selection rate over episodes of the skills experiment's `Select` trials.

Reads every `Select` trial's database (``db.sqlite.gz`` in the collection, or
``db.sqlite`` in a results folder of `tddp experiment`), and for each episode the skill
the plan selected at x2 (the database's branches) and the episode's total reward. Writes
``selection.json`` (per episode and trial, per window of 10 episodes, and the reward by
skill) and ``selection.png``/``.svg`` (the share of trials selecting shake, episode by
episode and per window, with 95 % Wilson intervals) next to this script.

    python paper/skills/selection.py                        # the committed collection
    python paper/skills/selection.py --folder runs/skills   # a results folder

No simulation; a few seconds.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import tddp  # noqa: E402
from tddp.experiments import mean_se, wilson  # noqa: E402

HERE = Path(__file__).resolve().parent
STAGE = "x2"
SKILL = "shake"
WIDTH = 10


def window_shares(choices: list[list[str | None]], skill: str, width: int) -> list[dict]:
    """Per window of ``width`` episodes, the share of selections that chose ``skill``.

    ``choices[t][i]`` is the skill trial t selected in episode i (None: no selection was
    recorded, e.g. an episode that failed to run; left out). The share is pooled over the
    trials' selections in the window, with its 95 % Wilson interval.
    """
    if width < 1:
        raise ValueError(f"window width must be at least 1, got {width}")
    length = max((len(c) for c in choices), default=0)
    rows = []
    for first in range(0, length, width):
        window = [c for trial in choices for c in trial[first : first + width] if c is not None]
        chosen = sum(c == skill for c in window)
        low, high = wilson(chosen, len(window)) if window else (math.nan, math.nan)
        rows.append(
            {
                "first": first + 1,
                "last": min(first + width, length),
                "chosen": chosen,
                "selections": len(window),
                "share": chosen / len(window) if window else math.nan,
                "low": low,
                "high": high,
            }
        )
    return rows


def reward_by_skill(episodes: list[dict], first: int) -> dict[str, dict]:
    """Mean ± SE of the total reward of episodes ``first``… (1-based) per selected skill."""
    out = {}
    for skill in sorted({e["skill"] for e in episodes if e["skill"] is not None}):
        rewards = [
            e["reward"]
            for e in episodes
            if e["skill"] == skill and e["index"] + 1 >= first and e["reward"] is not None
        ]
        mean, se = mean_se(rewards) if len(rewards) > 1 else (math.nan, math.nan)
        out[skill] = {"episodes": len(rewards), "mean": mean, "se": se}
    return out


def trial_databases(folder: Path, scratch: Path) -> list[tuple[int, Path]]:
    """(trial, database path) of the folder's Select trials, unpacking gzip copies."""
    found = []
    for trial in sorted((folder / "trials" / "Select").iterdir(), key=lambda p: int(p.name)):
        if not (trial / "result.json").is_file():
            continue  # not complete
        if (trial / "db.sqlite").is_file():
            source = scratch / f"{trial.name}.sqlite"
            shutil.copyfile(trial / "db.sqlite", source)  # read a copy: no -shm/-wal left
        elif (trial / "db.sqlite.gz").is_file():
            source = scratch / f"{trial.name}.sqlite"
            with gzip.open(trial / "db.sqlite.gz") as packed, open(source, "wb") as out:
                shutil.copyfileobj(packed, out)
        else:
            raise SystemExit(f"{trial}: complete trial without a database")
        found.append((int(trial.name), source))
    if not found:
        raise SystemExit(f"{folder}: no complete Select trial")
    return found


def read_episodes(folder: Path) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for trial, path in trial_databases(folder, Path(scratch)):
            with tddp.Database(path, readonly=True) as db:
                for row in db.episodes():
                    taken = db.branches(row.id).get(STAGE)
                    rows.append(
                        {
                            "trial": trial,
                            "index": row.index,
                            "status": row.status,
                            "reward": row.total_reward,
                            "skill": taken[1][0] if taken else None,
                        }
                    )
    return rows


def figure(per_episode: np.ndarray, windows: list[dict], trials: int, out: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.2))
    episodes = np.arange(1, per_episode.size + 1)
    ax.plot(episodes, per_episode, color="0.6", lw=0.8, label=f"each episode ({trials} trials)")
    centres = [(w["first"] + w["last"]) / 2 for w in windows]
    shares = [w["share"] for w in windows]
    errors = [
        [w["share"] - w["low"] for w in windows],
        [w["high"] - w["share"] for w in windows],
    ]
    ax.errorbar(
        centres, shares, yerr=errors, fmt="o-", color="C3", capsize=3,
        label=f"per {WIDTH} episodes, Wilson 95 %",
    )  # fmt: skip
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"share of trials selecting {SKILL} at {STAGE}")
    ax.set_title("skills experiment, Select: the planned skill over episodes")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=9)
    fig.tight_layout()
    for suffix in (".png", ".svg"):
        fig.savefig(out.with_suffix(suffix), dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", type=Path, default=HERE, help="collection or results folder")
    parser.add_argument("--out", type=Path, default=HERE, help="where the JSON and figure go")
    args = parser.parse_args(argv)
    start = time.time()
    episodes = read_episodes(args.folder)
    trials = sorted({e["trial"] for e in episodes})
    length = 1 + max(e["index"] for e in episodes)
    choices = [[None] * length for _ in trials]
    for e in episodes:
        choices[trials.index(e["trial"])][e["index"]] = e["skill"]
    windows = window_shares(choices, SKILL, WIDTH)
    per_episode = np.array(
        [np.mean([c[i] == SKILL for c in choices if c[i] is not None]) for i in range(length)]
    )
    revision = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
    ).stdout.strip()
    per_trial = {
        trial: {
            "shake_share_last_50": float(np.mean([c == SKILL for c in row[-50:] if c is not None])),
            "last_switch": max(
                (i + 1 for i in range(1, length) if row[i] is not None and row[i] != row[i - 1]),
                default=None,
            ),
        }
        for trial, row in zip(trials, choices, strict=True)
    }
    report = {
        "per_trial": per_trial,
        "command": " ".join([Path(sys.argv[0]).name, *(argv or sys.argv[1:])]),
        "revision": revision,
        "folder": str(args.folder),
        "trials": trials,
        "windows": windows,
        "reward_by_skill_last_50": reward_by_skill(episodes, first=length - 49),
        "reward_by_skill_all": reward_by_skill(episodes, first=1),
        "episodes": episodes,
        "seconds": time.time() - start,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "selection.json").write_text(json.dumps(report, indent=1) + "\n")
    figure(per_episode, windows, len(trials), args.out / "selection")
    print(f"{len(trials)} trials x {length} episodes; share selecting {SKILL} per window:")
    for w in windows:
        print(
            f"  episodes {w['first']:3d}-{w['last']:3d}: {w['chosen']:3d}/{w['selections']:3d}"
            f" = {w['share']:.2f} [{w['low']:.2f}, {w['high']:.2f}]"
        )
    for trial, stats in per_trial.items():
        print(
            f"  trial {trial}: {SKILL} in {100 * stats['shake_share_last_50']:.0f} % of the last 50"
            f" episodes; the selection last changed at episode {stats['last_switch']}"
        )
    for name, stats in report["reward_by_skill_last_50"].items():
        print(f"  last 50 episodes, {name}: {stats['episodes']} episodes, mean reward "
              f"{stats['mean']:+.3f} ± {stats['se']:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
