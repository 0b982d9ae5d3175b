"""B. The 2 × 2 on the real simulator: {expectation on, off} × {pushed episodes kept, removed}.

Model-1 of the fig7 trials (``paper/fig7``), with the fig7 Grad/Full and Grad/NoLWRex
planner settings, the same trials' model databases and the same test start states
(paired). The "kept" cells are fig7's own Grad/Full and Grad/NoLWRex test episodes: a
trial is deterministic for its seed, and ``--check`` re-runs them here to show that this
script reproduces them. The "removed" cells are new: the trial's Model-1 database without
its pushed episodes (``filtered.without_pushes``) is what the models learn
(``warm_start``), what the references are trained on and what the planner's initial
guesses come from, exactly where fig7 used the whole database.

A test episode is run as the fig7 offline trial runs it: the condition's resolved task
(``result.json``), a fresh planner, the references trained on the model database with
the trial's stream (``SeedSequence(seed, spawn_key=(2, 0))``, fig7's rounds and
tolerance), then ``tddp.run_episodes`` of episodes 0…9 from the trial's seed without
updating the models.

    python paper/why-lwrex/simulate.py --quick          # trial 0, 2 test episodes per cell
    python paper/why-lwrex/simulate.py --check 0        # re-run fig7's kept cells of trial 0
    python paper/why-lwrex/simulate.py --trials 10      # the removed cells of trials 0-9
    python paper/why-lwrex/simulate.py --summary        # the 2 × 2 of simulated.json

Results go to ``simulated.json`` (``simulated-quick.json``), rewritten after every
trial; a trial already there is skipped. Each cell's test episodes are kept in
``simulated/<cell>/<trial>.sqlite.gz``. Run it under ``nice -n 19``: one episode takes
about 1–4 s of one core.
"""

from __future__ import annotations

import argparse
import gzip
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import filtered
import lwrex_measures as measures
import numpy as np

import tddp
from tddp.experiments import paired_difference, warm_start, wilson

HERE = Path(__file__).resolve().parent
TESTS = 10
POSITION = 0  # Model-1 is fig7's first model set


def revision() -> str:
    return subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
    ).stdout.strip()


def fig7_result(condition: str, trial: int) -> dict:
    path = filtered.FIG7 / "trials" / filtered.CONDITIONS[condition] / str(trial) / "result.json"
    return json.loads(path.read_text(encoding="utf-8"))


def run_cell(condition: str, trial: int, models_path: Path, record_path: Path, episodes: int):
    """The condition's test episodes 0 … episodes−1 of ``trial`` planned on the models of
    ``models_path``; recorded in ``record_path``. Returns per-episode records."""
    result = fig7_result(condition, trial)
    offline = result["configuration"]["offline"]
    task = tddp.load_task(result["configuration"]["task"])
    rows = []
    with tddp.Database(models_path, readonly=True) as models:
        samples = warm_start(task, models)
        planner = task.planner()
        rng = np.random.default_rng(np.random.SeedSequence(result["seed"], spawn_key=(2, POSITION)))
        training = offline["reference_training"]
        report = planner.train_references(
            task, models, rng, training["rounds"], training["tolerance"]
        )
        record_path.parent.mkdir(parents=True, exist_ok=True)
        record = tddp.Database(record_path, task_name=task.name, task_hash=task.hash)
        try:
            tddp.run_episodes(
                task,
                range(episodes),
                result["seed"],
                record,
                planner=planner,
                models=models,
                update=False,
            )
            for row in sorted(record.episodes(), key=lambda r: r.index):
                obs = record.observations(row.id)
                rows.append(
                    {
                        "index": row.index,
                        "status": row.status,
                        "reason": row.reason,
                        "reward": row.total_reward,
                        "x0": obs["x0"].state.tolist(),
                        "a0": obs["x0"].action.tolist(),
                        "a1": obs["x1"].action.tolist(),
                        "x2": obs["x2"].state.tolist() if "x2" in obs else None,
                        "x4": obs["x4"].state.tolist() if "x4" in obs else None,
                        "pushed": "x2" in obs and measures.pushed(obs["x2"].state),
                        "seconds": None if row.ended is None else row.ended - row.started,
                    }
                )
        finally:
            record.close()
    return {
        "samples": samples,
        "references": None if report is None else report.as_dict(),
        "episodes": rows,
    }


def keep(path: Path, cell: str, trial: int) -> None:
    """A cell's episode database, gzip-compressed into ``simulated/<cell>/<trial>.sqlite.gz``."""
    target = HERE / "simulated" / cell / f"{trial}.sqlite.gz"
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "rb") as source, gzip.GzipFile(target, "wb", mtime=0) as out:
        shutil.copyfileobj(source, out)


#: The true landscape's ridge (paper/why-st5, A): best pour_x = −0.217 + 1.03 rcv_x (m)
RIDGE = (-0.217, 1.03)


def ridge_offset(rcv_x: float, pour_x: float) -> float:
    """How far an executed pour_x lay beyond (+) or short of (−) the true ridge (m)."""
    return float(pour_x - (RIDGE[0] + RIDGE[1] * rcv_x))


def summarise(out: dict) -> dict:
    """The 2 × 2 over the trials done: per cell the mean score [bootstrap 95 % over
    trials] and the failure rate [Wilson 95 %]; NoLWRex − Full with the pushed episodes
    kept (fig7's own episodes of the same trials) and removed, and their difference,
    paired over trials; the test episodes that pushed the receiver and the executed
    pour_x against the true ridge. A trial's score is its mean reward over its test
    episodes."""
    trials = sorted(int(t) for t in out["trials"])
    if not trials:
        return {}
    cells: dict[str, list[list[float]]] = {}
    pushed: dict[str, int] = {}
    offsets: dict[str, list[float]] = {}
    for condition in filtered.CONDITIONS:
        kept, removed = cell_name(condition, True), cell_name(condition, False)
        cells[kept] = [
            [e["reward"] for e in fig7_result(condition, t)["model_sets"]["Model-1"]["episodes"]]
            for t in trials
        ]
        cells[removed] = [
            [e["reward"] for e in out["trials"][str(t)]["cells"][removed]["episodes"]]
            for t in trials
        ]
        episodes = [e for t in trials for e in out["trials"][str(t)]["cells"][removed]["episodes"]]
        pushed[removed] = sum(e["pushed"] for e in episodes)
        offsets[removed] = [ridge_offset(e["x0"][0], e["a1"][0]) for e in episodes]
        pushed[kept], offsets[kept] = 0, []
        with tempfile.TemporaryDirectory() as scratch:
            for t in trials:
                database = filtered.trial_database(condition, t, Path(scratch))
                pushed[kept] += sum(1 for i in filtered.pushed_indices(database) if i < TESTS)
                with tddp.Database(database, readonly=True) as db:
                    for row in db.episodes():
                        if row.index < TESTS:
                            x1 = db.observations(row.id)["x1"]
                            offsets[kept].append(ridge_offset(x1.state[0], x1.action[0]))
    summary: dict = {"trials": trials, "cells": {}, "paired": {}}
    for cell, rewards in cells.items():
        scores = [float(np.mean(r)) for r in rewards]
        flat = [x for r in rewards for x in r]
        failures = sum(x < 0 for x in flat)
        low, high = wilson(failures, len(flat))
        d = paired_difference(scores, np.zeros(len(scores)))
        summary["cells"][cell] = {
            "score": {"mean": d.mean, "low": d.low, "high": d.high},
            "scores": scores,
            "failures": failures,
            "episodes": len(flat),
            "failure_rate": {"rate": failures / len(flat), "low": low, "high": high},
            "pushed_test_episodes": pushed.get(cell),
            "pour_x_minus_ridge": measures.quartiles(offsets[cell]),
        }

    def score(cell):
        return np.array(summary["cells"][cell]["scores"])

    gaps = {}
    for label, kept in (("kept", True), ("removed", False)):
        full, nolwrex = cell_name("Grad/Full", kept), cell_name("Grad/NoLWRex", kept)
        gaps[label] = score(nolwrex) - score(full)
        summary["paired"][f"NoLWRex - Full, pushes {label}"] = described(
            paired_difference(score(nolwrex), score(full))
        )
    summary["paired"]["(NoLWRex - Full) removed - kept"] = described(
        paired_difference(gaps["removed"], gaps["kept"])
    )
    for condition in filtered.CONDITIONS:
        summary["paired"][f"{condition}: removed - kept"] = described(
            paired_difference(score(cell_name(condition, False)), score(cell_name(condition, True)))
        )
    return summary


def described(d) -> dict:
    return {"mean": d.mean, "low": d.low, "high": d.high, "wins": d.wins, "losses": d.losses}


def save(out: dict, path: Path, run: dict, began: float) -> None:
    """Write ``out`` (atomically) with this run's wall time and the total over runs."""
    run["seconds"] = time.perf_counter() - began
    out["revision"] = revision()
    if path.name == "simulated.json":
        out["summary"] = summarise(out)
    out["seconds"] = sum(r["seconds"] for r in out["runs"])
    partial = path.with_suffix(".partial")
    partial.write_text(json.dumps(out, indent=1))
    partial.replace(path)


def cell_name(condition: str, kept: bool) -> str:
    return f"{filtered.CONDITIONS[condition]}-{'kept' if kept else 'removed'}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="trial 0, 2 test episodes")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--first", type=int, default=0, help="first trial")
    parser.add_argument(
        "--check", type=int, metavar="TRIAL", help="re-run fig7's kept cells of TRIAL"
    )
    parser.add_argument(
        "--summary", action="store_true", help="print the 2 × 2 of simulated.json and exit"
    )
    args = parser.parse_args(argv)
    if args.summary:  # (re)computed from the trials in simulated.json, and stored there
        path = HERE / "simulated.json"
        out = json.loads(path.read_text())
        out["summary"] = summarise(out)
        partial = path.with_suffix(".partial")
        partial.write_text(json.dumps(out, indent=1))
        partial.replace(path)
        print(json.dumps(out["summary"]["paired"], indent=1))
        return 0
    began = time.perf_counter()
    episodes = 2 if args.quick else TESTS
    if args.check is not None:
        trials, kept_cells, name = [args.check], (True,), f"simulated-check-{args.check}.json"
    else:
        first = 0 if args.quick else args.first
        trials = range(first, first + (1 if args.quick else args.trials))
        kept_cells, name = (False,), "simulated-quick.json" if args.quick else "simulated.json"
    path = HERE / name
    out = json.loads(path.read_text()) if path.exists() else {"trials": {}}
    run = {"command": " ".join(["python", *sys.argv]), "started": time.time(), "seconds": 0.0}
    out.setdefault("runs", []).append(run)
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for trial in trials:
            if str(trial) in out["trials"]:
                print(f"trial {trial}: already in {path.name}, skipped")
                continue
            source = filtered.model_database(trial, "Model-1", scratch)
            clean = scratch / f"trial-{trial}" / "Model-1-clean.sqlite"
            dropped = filtered.without_pushes(source, clean)["dropped"]
            block = {"pushed_in_model_database": dropped, "cells": {}}
            for kept in kept_cells:
                for condition in filtered.CONDITIONS:
                    cell = cell_name(condition, kept)
                    record = scratch / cell / f"{trial}.sqlite"
                    t0 = time.perf_counter()
                    block["cells"][cell] = run_cell(
                        condition, trial, source if kept else clean, record, episodes
                    )
                    block["cells"][cell]["seconds"] = time.perf_counter() - t0
                    if not args.quick and args.check is None:
                        keep(record, cell, trial)
                    if kept:  # fig7's own episodes of this cell, to compare with
                        recorded = fig7_result(condition, trial)["model_sets"]["Model-1"][
                            "episodes"
                        ]
                        block["cells"][cell]["fig7_rewards"] = [e["reward"] for e in recorded]
                    rewards = [e["reward"] for e in block["cells"][cell]["episodes"]]
                    print(
                        f"trial {trial} {cell}: rewards {np.round(rewards, 4).tolist()}", flush=True
                    )
            out["trials"][str(trial)] = block
            save(out, path, run, began)
    save(out, path, run, began)
    print(f"wrote {path} ({time.perf_counter() - began:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
