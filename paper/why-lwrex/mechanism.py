"""A. Why the LWR expectation improvement hurts on pouring: the mechanism, offline.

For each fig7 trial (``paper/fig7``) and model set, the St5 task's models are rebuilt
as ``tddp`` loads a model database (``tddp.load_task`` with the trial's own resolved
task, then ``warm_start``), in four variants:

* ``full``: the LWR expectation improvement on (Grad/Full's models);
* ``nolwrex``: off (Grad/NoLWRex's models, ``expectation: false``);
* ``full_clean``, ``nolwrex_clean``: the same, trained on the model database without
  its pushed episodes (receiver moved > 1 cm by x2, ``lwrex_measures.pushed``; every process
  loses those episodes, ``filtered.without_pushes``).

For every test episode of Grad/Full and Grad/NoLWRex (10 per trial and model set, the
same start states in both), each variant evaluates the actions that condition really
executed, from the observed x1 (``Task.evaluate``; x1 is known exactly, as when the
planner chose pour_x, pour_z there). Recorded per episode and variant:

* the predicted E[R2], var[R2], E[R4], var[R4] and J, against the rewards the episode
  really obtained;
* per learned process fed by an uncertain input (x2→x3, x3→x4): the input variances
  in the model's scaled units, their size relative to the kernel widths
  (``lwrex_measures.widening``: σ_d²/c_k² averaged over the kernels with their weights), the
  kernels' effective sample size with the improvement off and on, and the weight share
  of the pushed training episodes.

The check that the rebuilt models are the planners' own: each condition's own variant
must reproduce the J its planner recorded for the executed actions at x1.

    python paper/why-lwrex/mechanism.py            # 20 trials, Model-1 and Model-2 (~3 min)
    python paper/why-lwrex/mechanism.py --quick    # 3 trials, Model-1: mechanism-quick.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import filtered
import lwrex_measures as measures
import numpy as np

import tddp
from tddp.experiments import paired_difference, warm_start

HERE = Path(__file__).resolve().parent
VARIANTS = ("full", "nolwrex", "full_clean", "nolwrex_clean")
OWN = {"Grad/Full": "full", "Grad/NoLWRex": "nolwrex"}
UNCERTAIN = ("x2", "x3")  # the input stages of the processes whose input belief has Σ ≠ 0
REWARDED = ("x2", "x4")


def revision() -> str:
    return subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
    ).stdout.strip()


def with_expectation(task_spec: dict, on: bool) -> dict:
    """The resolved St5 task with every LWR model's ``expectation`` set to ``on``."""
    spec = json.loads(json.dumps(task_spec))
    for process in spec["processes"]:
        model = process["model"]
        if model.get("plugin") != "lwr":
            raise ValueError(f"process {process['from']}→{process['to']}: not an lwr model")
        model["expectation"] = on
    return spec


def built(task_spec: dict, database: Path):
    """A task whose models learned ``database``'s samples, as an experiment loads it."""
    task = tddp.load_task(task_spec)
    with tddp.Database(database, readonly=True) as db:
        warm_start(task, db)
    return task


def pushed_flags(database: Path) -> np.ndarray:
    """Per episode of ``database`` in index order, whether it pushed the receiver."""
    flags = []
    with tddp.Database(database, readonly=True) as db:
        for row in sorted(db.episodes(), key=lambda r: r.index):
            x2 = db.observations(row.id).get("x2")
            flags.append(x2 is not None and measures.pushed(x2.state))
    return np.array(flags, bool)


def kernel_view(task, flags: np.ndarray) -> dict:
    """Per process fed by an uncertain stage: its scaled samples, c_k², pushed flags."""
    out = {}
    for process in task.graph.processes:
        (source,) = process.inputs
        if source not in UNCERTAIN:
            continue
        model = process.model
        inputs, _ = model.samples
        if len(inputs) != len(flags):
            raise ValueError(
                f"process {source}→{process.output}: {len(inputs)} samples for "
                f"{len(flags)} episodes; expected one sample per episode"
            )
        scale = model.input_scale
        out[source] = {
            "output": process.output,
            "xi": inputs / scale,
            "scale": scale,
            "width_sq": model.kernel_widths**2,
            "pushed": flags,
        }
    return out


def kernels_at(view: dict, mean: np.ndarray, cov: np.ndarray) -> dict:
    """The input belief N(mean, cov) of one process against its kernels (module doc)."""
    xi = view["xi"]
    variance = np.diagonal(cov) / view["scale"] ** 2
    query = mean / view["scale"]
    off = measures.kernel_weights(query, np.zeros_like(variance), xi, view["width_sq"])
    on = measures.kernel_weights(query, variance, xi, view["width_sq"])
    ratio = measures.widening(variance, view["width_sq"], off)
    return {
        "variance_scaled": variance.tolist(),
        "widening": ratio.tolist(),
        "widening_max": float(ratio.max()),
        "n_eff_off": measures.effective_samples(off),
        "n_eff_on": measures.effective_samples(on),
        "pushed_share_off": measures.share(off, view["pushed"]),
        "pushed_share_on": measures.share(on, view["pushed"]),
    }


def episodes_of(condition: str, trial: int, model_set: int, scratch: Path) -> list[dict]:
    """The condition's test episodes of one model set (stored indices 10·set … +9)."""
    path = filtered.trial_database(condition, trial, scratch)
    out = []
    with tddp.Database(path, readonly=True) as db:
        for row in db.episodes():
            if row.index // 10 != model_set:
                continue
            if row.status != "done":
                raise ValueError(f"{path}: test episode {row.index} {row.status}")
            obs = db.observations(row.id)
            plan = [p.value for p in db.plans(row.id) if p.stage == "x1"]
            out.append(
                {
                    "index": row.index,
                    "x0": obs["x0"].state.tolist(),
                    "a0": obs["x0"].action.tolist(),
                    "x1": obs["x1"].state.tolist(),
                    "a1": obs["x1"].action.tolist(),
                    "r2": float(obs["x2"].reward),
                    "r4": float(obs["x4"].reward),
                    "reward": float(row.total_reward),
                    "pushed": measures.pushed(obs["x2"].state),
                    "planned_j": plan[-1],
                }
            )
    return out


def analyse_trial(trial: int, model_set: str, scratch: Path) -> list[dict]:
    position = filtered.MODEL_SETS.index(model_set)
    result = json.loads(
        (filtered.FIG7 / "trials" / "Grad-Full" / str(trial) / "result.json").read_text()
    )
    base = result["configuration"]["task"]
    source = filtered.model_database(trial, model_set, scratch)
    clean = scratch / f"trial-{trial}" / f"{model_set}-clean.sqlite"
    if not clean.exists():
        filtered.without_pushes(source, clean)
    databases = {"": source, "_clean": clean}
    tasks, views = {}, {}
    for suffix, database in databases.items():
        flags = pushed_flags(database)
        for name, on in (("full", True), ("nolwrex", False)):
            tasks[name + suffix] = built(with_expectation(base, on), database)
            views[name + suffix] = kernel_view(tasks[name + suffix], flags)
    rows = []
    for condition in OWN:
        for episode in episodes_of(condition, trial, position, scratch):
            row = {"trial": trial, "model_set": model_set, "condition": condition, **episode}
            actions = {"x1": dict(zip(("pour_x", "pour_z"), episode["a1"], strict=True))}
            for variant, task in tasks.items():
                evaluation = task.evaluate("x1", np.array(episode["x1"]), actions)
                entry = {
                    "J": evaluation.value,
                    "expected": dict(evaluation.expected),
                    "variance": dict(evaluation.variance),
                    "kernels": {},
                }
                for stage in UNCERTAIN:
                    mean, cov = evaluation.beliefs[stage]
                    entry["kernels"][stage] = kernels_at(views[variant][stage], mean, cov)
                row[variant] = entry
            own = row[OWN[condition]]["J"]
            if not np.isclose(own, episode["planned_j"], rtol=1e-6, atol=1e-9):
                raise AssertionError(
                    f"trial {trial} {condition} episode {episode['index']}: the rebuilt "
                    f"models give J = {own}, the planner recorded {episode['planned_j']}"
                )
            rows.append(row)
    return rows


# -- summaries ---------------------------------------------------------------------------
def interval(values) -> dict:
    d = paired_difference(values, np.zeros(len(values)))
    return {"mean": d.mean, "low": d.low, "high": d.high, "n": d.count}


def paired(a, b) -> dict:
    d = paired_difference(a, b)
    return {"mean": d.mean, "low": d.low, "high": d.high, "wins": d.wins, "losses": d.losses}


def predicted(row: dict, variant: str, stage: str) -> tuple[float, float]:
    """(E[R], sd[R]) of ``stage`` (``total``: J and the sd of R2 + R4, the stages'
    rewards taken as independent, as J's variance is not propagated jointly)."""
    entry = row[variant]
    if stage == "total":
        return entry["J"], float(np.sqrt(sum(entry["variance"][s] for s in REWARDED)))
    return entry["expected"][stage], float(np.sqrt(entry["variance"][stage]))


def obtained(row: dict, stage: str) -> float:
    return {"x2": row["r2"], "x4": row["r4"], "total": row["reward"]}[stage]


def calibration(rows: list[dict], condition: str, variant: str) -> dict:
    """Per rewarded stage and in total: mean predicted − obtained over each trial's test
    episodes, then over trials [bootstrap 95 %]; the median predicted sd; the share of
    episodes whose obtained reward lies within ±1 predicted sd."""
    mine = [r for r in rows if r["condition"] == condition]
    out = {}
    for stage in (*REWARDED, "total"):

        def bias(r, stage=stage):
            return predicted(r, variant, stage)[0] - obtained(r, stage)

        _, per_trial = measures.per_trial_means(mine, lambda r: r["trial"], bias)
        sds = [predicted(r, variant, stage)[1] for r in mine]
        within = [abs(bias(r)) <= predicted(r, variant, stage)[1] for r in mine]
        out[stage] = {
            "bias": interval(per_trial),
            "bias_per_trial": per_trial.tolist(),
            "sd": measures.quartiles(sds),
            "within_1sd": float(np.mean(within)),
            "predicted_mean": float(np.mean([predicted(r, variant, stage)[0] for r in mine])),
            "obtained_mean": float(np.mean([obtained(r, stage) for r in mine])),
        }
    return out


def kernel_summary(rows: list[dict], condition: str, variant: str) -> dict:
    mine = [r for r in rows if r["condition"] == condition]
    out = {}
    for stage in UNCERTAIN:
        k = [r[variant]["kernels"][stage] for r in mine]
        out[stage] = {
            name: measures.quartiles([e[name] for e in k])
            for name in (
                "widening_max",
                "n_eff_off",
                "n_eff_on",
                "pushed_share_off",
                "pushed_share_on",
            )
        }
        dims = np.array([e["widening"] for e in k])
        out[stage]["widening_per_dim"] = [
            measures.quartiles(dims[:, d]) for d in range(dims.shape[1])
        ]
        variance = np.array([e["variance_scaled"] for e in k])
        out[stage]["variance_scaled_per_dim"] = [
            measures.quartiles(variance[:, d]) for d in range(variance.shape[1])
        ]
    return out


def summarise(rows: list[dict], model_set: str) -> dict:
    rows = [r for r in rows if r["model_set"] == model_set]
    out = {"conditions": {}, "gaps": {}}
    for condition in OWN:
        block = {}
        for variant in VARIANTS:
            block[variant] = {
                "calibration": calibration(rows, condition, variant),
                "kernels": kernel_summary(rows, condition, variant),
            }
        mine = [r for r in rows if r["condition"] == condition]
        block["obtained"] = {
            "reward": interval(
                measures.per_trial_means(mine, lambda r: r["trial"], lambda r: r["reward"])[1]
            ),
            "failures": int(sum(r["reward"] < 0 for r in mine)),
            "pushed_test_episodes": int(sum(r["pushed"] for r in mine)),
            "episodes": len(mine),
        }
        out["conditions"][condition] = block
    # The gap between the conditions' own optimism: (Full's bias) − (NoLWRex's bias),
    # paired over trials, each condition's model at its own actions; then the same with
    # the models trained without pushes, at the same actions.
    for label, (a, b) in {
        "kept": ("full", "nolwrex"),
        "clean": ("full_clean", "nolwrex_clean"),
    }.items():
        gap = {}
        for stage in (*REWARDED, "total"):
            full = out["conditions"]["Grad/Full"][a]["calibration"][stage]["bias_per_trial"]
            nolwrex = out["conditions"]["Grad/NoLWRex"][b]["calibration"][stage]["bias_per_trial"]
            gap[stage] = paired(full, nolwrex)
        out["gaps"][label] = gap
    # At the same actions: the improvement's own effect on the prediction, E[R] with it
    # on − off, per condition's actions, paired over trials
    out["same_actions"] = {}
    for condition in OWN:
        mine = [r for r in rows if r["condition"] == condition]
        block = {}
        for label, (a, b) in {
            "kept": ("full", "nolwrex"),
            "clean": ("full_clean", "nolwrex_clean"),
        }.items():
            for stage in (*REWARDED, "total"):
                _, pa = measures.per_trial_means(
                    mine, lambda r: r["trial"], lambda r, s=stage, v=a: predicted(r, v, s)[0]
                )
                _, pb = measures.per_trial_means(
                    mine, lambda r: r["trial"], lambda r, s=stage, v=b: predicted(r, v, s)[0]
                )
                block[f"{label}_{stage}"] = paired(pa, pb)
        out["same_actions"][condition] = block
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 trials, Model-1 only")
    parser.add_argument("--trials", type=int, default=20)
    args = parser.parse_args(argv)
    began = time.perf_counter()
    trials = range(3 if args.quick else args.trials)
    sets = ("Model-1",) if args.quick else filtered.MODEL_SETS
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for trial in trials:
            for model_set in sets:
                rows.extend(analyse_trial(trial, model_set, Path(scratch)))
            print(f"trial {trial}: {len(rows)} rows", flush=True)
    out = {
        "revision": revision(),
        "command": " ".join(["python", *sys.argv]),
        "trials": list(trials),
        "summary": {s: summarise(rows, s) for s in sets},
        "episodes": rows,
    }
    out["seconds"] = time.perf_counter() - began
    name = "mechanism-quick.json" if args.quick else "mechanism.json"
    (HERE / name).write_text(json.dumps(out, separators=(",", ":")))  # 800 rows: compact
    print(f"wrote {HERE / name} ({out['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
