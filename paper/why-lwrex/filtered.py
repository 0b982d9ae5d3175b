"""Model databases without the pushed episodes, and the fig7 data this folder reads.

``paper/fig7`` keeps each trial's random-action model databases
(``models/trial-K/Model-{1,2}-*.sqlite.gz``) and the Grad/Full and Grad/NoLWRex trials'
own databases (``trials/<condition>/K/db.sqlite.gz``: the test episodes, with their start
states, the actions the planner chose and the states and rewards that followed).

``without_pushes`` writes a copy of a model database that leaves out every episode whose
receiver was pushed (``lwrex_measures.pushed``: moved > 1 cm by x2), through ``tddp.Database``'s
own reads and writes, so that ``tddp`` loads it as it loads any database. Episode indices,
seeds, states, actions, rewards and plans are kept as they were.

    python paper/why-lwrex/filtered.py           # prints, per trial, the pushed episodes
                                                   # of Model-1 and Model-2 (no simulation)
"""

from __future__ import annotations

import gzip
import shutil
import sys
import tempfile
from pathlib import Path

import lwrex_measures as measures

import tddp

HERE = Path(__file__).resolve().parent
FIG7 = HERE.parent / "fig7"
CONDITIONS = {"Grad/Full": "Grad-Full", "Grad/NoLWRex": "Grad-NoLWRex"}
MODEL_SETS = ("Model-1", "Model-2")


def unpacked(gz: Path, target: Path) -> Path:
    """``gz`` decompressed to ``target`` (done once; a later call reuses it)."""
    if not gz.is_file():
        raise FileNotFoundError(f"{gz}: not found (paper/fig7 holds the fig7 databases)")
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(".partial")
        with gzip.open(gz, "rb") as source, open(partial, "wb") as out:
            shutil.copyfileobj(source, out)
        partial.replace(target)
    return target


def model_database(trial: int, model_set: str, scratch: Path) -> Path:
    """Trial ``trial``'s random-action database of ``model_set``, unpacked into ``scratch``."""
    folder = FIG7 / "models" / f"trial-{trial}"
    found = sorted(folder.glob(f"{model_set}-*.sqlite.gz"))
    if len(found) != 1:
        raise FileNotFoundError(
            f"{folder}: expected one {model_set}-*.sqlite.gz, found {len(found)}"
        )
    return unpacked(found[0], scratch / f"trial-{trial}" / found[0].name[: -len(".gz")])


def trial_database(condition: str, trial: int, scratch: Path) -> Path:
    """The fig7 trial's own database (its test episodes), unpacked into ``scratch``."""
    folder = FIG7 / "trials" / CONDITIONS[condition] / str(trial)
    return unpacked(folder / "db.sqlite.gz", scratch / CONDITIONS[condition] / f"{trial}.sqlite")


def pushed_indices(path: Path) -> list[int]:
    """Indices of the episodes of a St5 database whose receiver was pushed by x2."""
    out = []
    with tddp.Database(path, readonly=True) as db:
        for row in db.episodes():
            observations = db.observations(row.id)
            if "x2" in observations and measures.pushed(observations["x2"].state):
                out.append(row.index)
    return out


def without_pushes(source: Path, target: Path) -> dict:
    """Write ``target``: ``source`` without its pushed episodes. Returns what was kept.

    Raises:
        FileExistsError: ``target`` exists (a database is never overwritten).
        tddp.TddpError: ``source`` holds an episode that is still running.
    """
    if target.exists():
        raise FileExistsError(f"{target}: exists; remove it or choose another path")
    target.parent.mkdir(parents=True, exist_ok=True)
    kept, dropped = [], []
    with tddp.Database(source, readonly=True) as db:
        rows = db.episodes()
        names = {(r.task_name, r.task_hash) for r in rows}
        if len(names) != 1:
            raise tddp.TddpError(f"{source}: episodes of {len(names)} tasks; expected one")
        ((task_name, task_hash),) = names
        partial = target.with_name(target.name + ".partial")
        partial.unlink(missing_ok=True)
        with tddp.Database(partial, task_name=task_name, task_hash=task_hash) as out:
            for row in rows:
                if row.status == "running":
                    raise tddp.TddpError(f"{source}: episode {row.index} is still running")
                observations = db.observations(row.id)
                x2 = observations.get("x2")
                if x2 is not None and measures.pushed(x2.state):
                    dropped.append(row.index)
                    continue
                episode = out.begin_episode(row.index, row.seed)
                for stage, seen in observations.items():
                    out.record_observation(episode, stage, seen.state, seen.action, seen.reward)
                for plan in db.plans(row.id):
                    out.record_plan(
                        episode, plan.stage, plan.planner, plan.value, plan.seconds, plan.iterations
                    )
                out.finish_episode(episode, row.status, row.reason, row.total_reward)
                kept.append(row.index)
    partial.replace(target)
    return {"kept": kept, "dropped": dropped}


def main() -> int:
    with tempfile.TemporaryDirectory() as scratch:
        for trial in range(20):
            line = [f"trial {trial:2d}"]
            for model_set in MODEL_SETS:
                path = model_database(trial, model_set, Path(scratch))
                with tddp.Database(path, readonly=True) as db:
                    total = len(db.episodes())
                line.append(f"{model_set}: {len(pushed_indices(path))}/{total} pushed")
            print("  ".join(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
