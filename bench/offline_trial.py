"""Where the time of one off-line trial goes: warm start, reference training, plans, simulation.

    python bench/offline_trial.py                                   # fig7.yaml, trial 0
    python bench/offline_trial.py --conditions Grad/Full Grad/NoRef --test-episodes 2
    python bench/offline_trial.py --out runs/fig7 --profile         # also cProfile's top 25

Runs trial ``--trial`` of an off-line experiment (default ``tasks/pouring/experiments/fig7.yaml``)
for the chosen conditions and every model set, step by step as an experiment's worker runs
it (`tddp.experiments.trials`), with a timer around each step. The trial's random-action
databases are learned first unless ``--out`` (a results folder) already holds them
complete; their time is reported but not part of the trial. Per condition and model set
the table gives: the warm start (the models built from the database), the reference
training (its rounds), and per test episode the plans, the seconds per plan, the LWR
queries per plan (rows asked of every process model, over ``predict`` calls) and the rest
of the episode (simulation and recording). Test episodes are written to a temporary
database; the results folder is only read.

Writes bench/results/offline_trial.json. The figures depend on the machine's load: say it.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import numpy as np  # noqa: E402
from _table import report  # noqa: E402

from tddp.core.database import Database  # noqa: E402
from tddp.core.learning import open_database, warm_start  # noqa: E402
from tddp.core.runner import run_episodes  # noqa: E402
from tddp.core.task import load_task  # noqa: E402
from tddp.experiments import load_experiment  # noqa: E402
from tddp.experiments.items import plan_items  # noqa: E402
from tddp.experiments.trials import model_set_complete, run_model_set  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FIG7 = ROOT / "tasks" / "pouring" / "experiments" / "fig7.yaml"


class Meter:
    """Seconds and calls of the wrapped methods (instance attributes shadow the class's)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.rows: dict[str, int] = {}

    def wrap(self, owner, method: str, name: str, rows=None):
        original = getattr(owner, method)

        def timed(*args, **kwargs):
            began = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - began
                self.calls[name] = self.calls.get(name, 0) + 1
                if rows is not None:
                    self.rows[name] = self.rows.get(name, 0) + rows(*args)

        setattr(owner, method, timed)

    def reset(self) -> None:
        self.seconds.clear()
        self.calls.clear()
        self.rows.clear()


class TimedEnvironment:
    """An environment whose reset, step and select are timed by ``meter``."""

    def __init__(self, env, meter: Meter):
        self._env = env
        for method in ("reset", "step", "select"):
            if hasattr(env, method):
                setattr(self, method, self._timed(getattr(env, method), meter))

    @staticmethod
    def _timed(function, meter: Meter):
        def timed(*args, **kwargs):
            began = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                meter.seconds["simulation"] = (
                    meter.seconds.get("simulation", 0.0) + time.perf_counter() - began
                )

        return timed

    def close(self):
        self._env.close()

    def __getattr__(self, name):
        return getattr(self._env, name)


class Episodes:
    """Per test episode: plans, plan seconds, LWR rows and calls, simulation seconds."""

    def __init__(self, meter: Meter):
        self.meter = meter
        self.rows: list[dict] = []

    def on_episode(self, outcome) -> None:
        m = self.meter
        self.rows.append(
            {
                "index": outcome.index,
                "reward": outcome.total_reward,
                "seconds": outcome.seconds,
                "plans": m.calls.get("plan", 0),
                "plan_seconds": m.seconds.get("plan", 0.0),
                "lwr_calls": m.calls.get("lwr", 0),
                "lwr_rows": m.rows.get("lwr", 0),
                "lwr_seconds": m.seconds.get("lwr", 0.0),
                "simulation_seconds": m.seconds.get("simulation", 0.0),
            }
        )
        m.reset()


def instrument(task, planner, meter: Meter) -> None:
    for process in task.graph.processes:
        if process.model.learned:
            meter.wrap(process.model, "predict", "lwr", rows=lambda mean, *rest: len(mean))
    meter.wrap(planner, "plan", "plan")
    make_environment = task.environment
    task.environment = lambda: TimedEnvironment(make_environment(), meter)


def run_condition(item, model_set, position: int, tests: int, record_dir: Path) -> dict:
    """One condition and model set of the trial, timed step by step."""
    meter = Meter()
    out: dict = {"condition": item.condition, "model_set": model_set.name}
    began = time.perf_counter()
    task = load_task(item.task)
    out["load_s"] = time.perf_counter() - began
    with Database(model_set.database, readonly=True) as models:
        began = time.perf_counter()
        out["samples"] = warm_start(task, models)
        out["warm_start_s"] = time.perf_counter() - began
        planner = task.planner()
        instrument(task, planner, meter)
        out["training_s"], out["training_rounds"], out["training_lwr_rows"] = 0.0, 0, 0
        train = getattr(planner, "train_references", None)
        if item.offline.train_references and train is not None:
            rng = np.random.default_rng(np.random.SeedSequence(item.seed, spawn_key=(2, position)))
            began = time.perf_counter()
            training = train(
                task,
                models,
                rng,
                item.offline.reference_passes,
                item.offline.reference_tolerance,
            )
            out["training_s"] = time.perf_counter() - began
            if training is not None:
                out["training_rounds"] = training.rounds
                out["training_updates"] = training.updates
            out["training_lwr_rows"] = meter.rows.get("lwr", 0)
        meter.reset()
        path = record_dir / f"{item.folder}-{position}.sqlite"
        record = open_database(task, path)
        episodes = Episodes(meter)
        try:
            run_episodes(
                task,
                range(tests),
                item.seed,
                record,
                planner=planner,
                models=models,
                stored_index=lambda test, position=position: position * tests + test,
                update=False,
                callbacks=[episodes],
            )
        finally:
            record.close()
    out["episodes"] = episodes.rows
    return out


def summary_row(result: dict) -> list:
    episodes = result["episodes"]
    count = max(len(episodes), 1)
    plans = sum(e["plans"] for e in episodes)
    plan_s = sum(e["plan_seconds"] for e in episodes)
    rows = sum(e["lwr_rows"] for e in episodes)
    calls = sum(e["lwr_calls"] for e in episodes)
    lwr_s = sum(e["lwr_seconds"] for e in episodes)
    episode_s = sum(e["seconds"] for e in episodes)
    simulation = sum(e["simulation_seconds"] for e in episodes)
    return [
        result["condition"],
        result["model_set"],
        result["samples"],
        round(result["warm_start_s"], 3),
        round(result["training_s"], 2),
        result["training_rounds"],
        len(episodes),
        round(plans / count, 2),
        round(plan_s / max(plans, 1), 3),
        round(rows / max(plans, 1)),
        round(calls / max(plans, 1)),
        round(lwr_s / max(plan_s, 1e-12), 2),
        round(simulation / count, 2),
        round(episode_s / count, 2),
    ]


COLUMNS = [
    "condition",
    "model set",
    "samples",
    "warm start s",
    "training s",
    "rounds",
    "tests",
    "plans/ep",
    "s/plan",
    "LWR rows/plan",
    "LWR calls/plan",
    "LWR share",
    "simulation s/ep",
    "s/ep",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, default=FIG7)
    parser.add_argument("--conditions", nargs="+", default=["Grad/Full", "Grad/NoRef"])
    parser.add_argument("--trial", type=int, default=0)
    parser.add_argument("--test-episodes", type=int, default=None, help="default: the file's")
    parser.add_argument("--out", type=Path, default=None, help="results folder (databases)")
    parser.add_argument("--profile", action="store_true", help="cProfile; print the top 25")
    args = parser.parse_args()
    experiment = load_experiment(args.experiment)
    if experiment.spec.kind != "offline":
        parser.error(f"{args.experiment}: not an off-line experiment")
    unknown = set(args.conditions) - {c.name for c in experiment.conditions}
    if unknown:
        parser.error(f"unknown conditions {sorted(unknown)}; the file has "
                     f"{[c.name for c in experiment.conditions]}")  # fmt: skip
    with tempfile.TemporaryDirectory() as scratch:
        directory = (args.out or Path(scratch) / "results").resolve()
        model_items, trial_items = plan_items(experiment, directory, [], None)
        items = [i for i in trial_items if i.trial == args.trial and i.condition in args.conditions]
        needed = {m.database for i in items for m in i.offline.model_sets}
        learning = []
        for model in model_items:
            if model.database in needed and not model_set_complete(
                model.database, model.episodes, model.seed
            ):
                began = time.perf_counter()
                run_model_set(model)
                learning.append(
                    {
                        "model_set": model.name,
                        "episodes": model.episodes,
                        "seconds": time.perf_counter() - began,
                    }  # fmt: skip
                )
        profiler = cProfile.Profile() if args.profile else None
        results = []
        record_dir = Path(scratch) / "tests"
        record_dir.mkdir()
        if profiler is not None:
            profiler.enable()
        for item in items:
            tests = args.test_episodes or item.offline.test_episodes
            for position, model_set in enumerate(item.offline.model_sets):
                results.append(run_condition(item, model_set, position, tests, record_dir))
        if profiler is not None:
            profiler.disable()
            pstats.Stats(profiler).sort_stats("cumulative").print_stats(25)
            pstats.Stats(profiler).sort_stats("tottime").print_stats(25)
    for entry in learning:
        print(f"learned {entry['model_set']}: {entry['episodes']} random-action episodes "
              f"in {entry['seconds']:.1f} s")  # fmt: skip
    report(
        "offline_trial",
        COLUMNS,
        [summary_row(r) for r in results],
        {
            "experiment": str(args.experiment),
            "trial": args.trial,
            "load_average": list(os.getloadavg()),
            "learning": learning,
            "results": results,
        },
    )


if __name__ == "__main__":
    main()
