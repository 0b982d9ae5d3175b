"""Which pouring skill is the better one, over start states: tipping or shaking.

    python bench/pouring_skills.py [--states 100] [--draws 3] [--source narrow_mouth]
                                   [--material bouncy] [--receiver default] [--workers 1]
                                   [--name pouring-skills-narrow-mouth]

A start state k (k = 0 … K−1) is the episode seed k (the receiver's position) with a
reasonable grasp and pouring point drawn from ``default_rng(1000 + k)`` as in
``bench/pouring.py --actions reasonable`` (h_g in [0.25, 0.45], pour_x = the receiver's x
+ [−0.2, −0.14], pour_z in [0.3, 0.45]). From it, each skill runs with R parameter draws,
uniform within the skill's bounds; draw j of state k comes from ``default_rng([2000, k, j])``
(tip's parameters first, then shake's), so every variant and every run sees the same
draws. Each of the 2·K·R episodes is reset → grasp → move → skill, scored by
a_rcv − a_spill at x4 (the x2 penalty is the same for both skills: the move is identical).

A skill is *the better one* at a start state when its mean reward over the R draws is
higher: the mean is the skill's expected reward under random parameters, which is what
the choice is worth before its parameters are planned (the best of R would reward the
skill whose outcome is more scattered). The table gives, per state, both skills' mean
reward and the winner; the summary the win shares with Wilson 95 % intervals, the paired
mean difference tip − shake with its bootstrap 95 % interval (over start states), each
skill's end reasons over its K·R episodes, and, for comparison, the shares by the best of
the R draws.

Episodes are appended to ``bench/results/NAME.episodes.jsonl`` as they finish; a rerun with
the same settings continues from there (delete the file to start again). ``--workers``
runs episodes in that many processes; results do not depend on it.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _table import RESULTS, report  # noqa: E402
from pouring import draw_actions  # noqa: E402
from tddp_pouring import PouringEpisode, scene, stages  # noqa: E402

from tddp.experiments.statistics import paired_difference, wilson  # noqa: E402

SKILLS = ("tip", "shake")


def skill_parameters(state: int, draw: int) -> dict[str, np.ndarray]:
    """Draw ``draw`` of both skills' parameters at start state ``state``."""
    rng = np.random.default_rng([2000, state, draw])
    return {skill: rng.uniform(*stages.SKILL_ACTION_BOUNDS[skill].T) for skill in SKILLS}


_episode: PouringEpisode | None = None


def _start_worker(settings: dict) -> None:
    global _episode
    names = ("material", "receiver", "source")
    _episode = PouringEpisode(record=False, **{k: settings[k] for k in names})


def run_one(job: tuple[int, str, int]) -> dict:
    """One episode: start state, skill, draw → its outcome."""
    state, skill, draw = job
    start = time.perf_counter()
    episode = _episode
    x0 = episode.reset(state)["x0"]
    h_g, pour_x, pour_z = draw_actions("reasonable", state, float(x0[0]))
    episode.grasp(h_g)
    episode.move(pour_x, pour_z)
    params = skill_parameters(state, draw)[skill]
    x4 = getattr(episode, skill)(*params)["x4"]
    result = episode.result()
    return {
        "state": state,
        "skill": skill,
        "draw": draw,
        "parameters": [float(v) for v in params],
        "reward": float(stages.amount_reward(x4)),
        "end": result.end_reason,
        "received": result.counts["rcv"],
        "spilled": result.counts["spill"],
        "tunnelled": result.tunnelled,
        "sim_s": result.sim_time,
        "wall_s": time.perf_counter() - start,
    }


def _settings(args) -> dict:
    """What the episodes depend on besides the seeds (a log is only continued with these)."""
    return {
        "material": args.material,
        "receiver": args.receiver,
        "source": args.source,
        "ball_friction": scene.BALL_FRICTION.get(args.material, 0.0),
        "lip": scene.SOURCES[args.source].lip,
        "solver": scene.SOLVER.get(args.material, "Newton"),
    }


def _load(path: Path, settings: dict) -> dict[tuple[int, str, int], dict]:
    """Episodes already recorded with the same settings."""
    done = {}
    if not path.exists():
        return done
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as error:
            raise SystemExit(
                f"{path}:{number}: not a JSON line ({error}); fix or delete it"
            ) from error
        if row.get("settings") != settings:
            raise SystemExit(
                f"{path}:{number}: recorded with {row.get('settings')}, not {settings}; "
                "use another --name or delete the file"
            )
        done[(row["state"], row["skill"], row["draw"])] = row
    return done


def _shares(wins: int, losses: int, ties: int) -> dict:
    n = wins + losses + ties
    return {
        "tip_better": wins,
        "shake_better": losses,
        "ties": ties,
        "tip_better_wilson95": wilson(wins, n),
        "shake_better_wilson95": wilson(losses, n),
    }


def summarise(args, episodes: dict) -> None:
    """Table and summary over the start states 0 … K−1 whose 2·R episodes are all recorded
    (all K unless the run was interrupted)."""
    R = args.draws
    K = 0
    while K < args.states and all((K, s, j) in episodes for s in SKILLS for j in range(R)):
        K += 1
    if K < args.states:
        print(f"only the first {K} of {args.states} start states are complete; summarising those")
    if K == 0:
        return
    reward = {
        s: np.array([[episodes[(k, s, j)]["reward"] for j in range(R)] for k in range(K)])
        for s in SKILLS
    }
    mean = {s: reward[s].mean(axis=1) for s in SKILLS}
    best = {s: reward[s].max(axis=1) for s in SKILLS}
    rows = []
    for k in range(K):
        d = mean["tip"][k] - mean["shake"][k]
        rows.append(
            [
                k,
                round(float(mean["tip"][k]), 4),
                round(float(mean["shake"][k]), 4),
                "tip" if d > 0 else "shake" if d < 0 else "tie",
            ]
        )
    by_mean = paired_difference(mean["tip"], mean["shake"])
    by_best = paired_difference(best["tip"], best["shake"])
    ends = {
        s: {
            reason: sum(
                1
                for (k, skill, j), e in episodes.items()
                if skill == s and k < K and j < R and e["end"] == reason
            )
            for reason in ("poured", "spilled", "timeout", "empty")
        }
        for s in SKILLS
    }
    chosen = [e for (k, s, j), e in episodes.items() if k < K and j < R]
    summary = {
        **_settings(args),
        "opening_m": scene.SOURCES[args.source].opening,
        "states": K,
        "draws": R,
        "episodes": len(chosen),
        "better_by": "mean reward over the draws",
        "mean_reward": {s: float(mean[s].mean()) for s in SKILLS},
        "paired_tip_minus_shake": [by_mean.mean, by_mean.low, by_mean.high],
        **_shares(by_mean.wins, by_mean.losses, by_mean.ties),
        "by_best_of_draws": _shares(by_best.wins, by_best.losses, by_best.ties),
        "end_reasons": ends,
        "tunnelled": int(sum(e["tunnelled"] for e in chosen)),
        "median_wall_s": float(np.median([e["wall_s"] for e in chosen])),
        "median_sim_s": float(np.median([e["sim_s"] for e in chosen])),
    }
    report(
        args.name,
        ["state", "tip mean R", "shake mean R", "better"],
        rows,
        extra={"summary": summary},
    )

    def share(count: int) -> str:
        low, high = wilson(count, K)
        return f"{count} ({100 * count / K:.0f} %, Wilson 95 % {100 * low:.0f}–{100 * high:.0f} %)"

    print(
        f"\n{K} start states x {R} draws per skill ({args.material}, {args.receiver} receiver, "
        f"{args.source} source; better = higher mean reward over the draws):\n"
        f"  tip better   {share(by_mean.wins)}\n"
        f"  shake better {share(by_mean.losses)}\n"
        f"  ties         {by_mean.ties}\n"
        f"  mean a_rcv − a_spill: tip {summary['mean_reward']['tip']:.4f}, shake "
        f"{summary['mean_reward']['shake']:.4f}; tip − shake {by_mean.mean:+.4f}, bootstrap 95 % "
        f"[{by_mean.low:+.4f}, {by_mean.high:+.4f}]\n"
        f"  by the best of the draws: tip {by_best.wins}, shake {by_best.losses}, "
        f"ties {by_best.ties}\n"
        f"  end reasons over {K * R} episodes each: tip {ends['tip']}, shake {ends['shake']}\n"
        f"  median episode: {summary['median_sim_s']:.1f} s simulated, "
        f"{summary['median_wall_s']:.1f} s wall"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=100, help="K start states (seeds 0 … K−1)")
    parser.add_argument("--draws", type=int, default=3, help="R parameter draws per skill")
    parser.add_argument("--material", default="rough", choices=sorted(scene.MATERIALS))
    parser.add_argument("--receiver", default="default", choices=sorted(scene.RECEIVERS))
    parser.add_argument("--source", default="narrow_mouth", choices=sorted(scene.SOURCES))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--name", default=None, help="results file bench/results/NAME.json")
    args = parser.parse_args()
    if args.states < 1 or args.draws < 1 or args.workers < 1:
        parser.error("--states, --draws and --workers must be at least 1")
    args.name = args.name or f"pouring-skills-{args.source}-{args.material}-{args.receiver}"
    settings = _settings(args)
    RESULTS.mkdir(exist_ok=True)
    log = RESULTS / f"{args.name}.episodes.jsonl"
    episodes = _load(log, settings)
    jobs = [
        (k, s, j)
        for k in range(args.states)
        for s in SKILLS
        for j in range(args.draws)
        if (k, s, j) not in episodes
    ]
    print(f"{len(episodes)} episodes recorded in {log}, {len(jobs)} to run", flush=True)
    try:
        _run(args, settings, jobs, episodes, log)
    finally:
        summarise(args, episodes)


def _run(args, settings: dict, jobs: list, episodes: dict, log: Path) -> None:
    if jobs:
        with log.open("a") as out:
            if args.workers == 1:
                _start_worker(settings)
                results = map(run_one, jobs)
                pool = None
            else:
                pool = multiprocessing.Pool(args.workers, _start_worker, (settings,))
                results = pool.imap(run_one, jobs)
            for done, row in enumerate(results, 1):
                episodes[(row["state"], row["skill"], row["draw"])] = row
                out.write(json.dumps({"settings": settings, **row}) + "\n")
                out.flush()
                if done % 10 == 0 or done == len(jobs):
                    print(f"  {done}/{len(jobs)} episodes", flush=True)
            if pool is not None:
                pool.close()
                pool.join()


if __name__ == "__main__":
    main()
