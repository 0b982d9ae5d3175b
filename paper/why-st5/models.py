"""Which St5 model is the bottleneck: LWR's prediction errors, and J at x1 against the truth.

For each of the 10 St5 trials of ``paper/fig9``, with the St5 task's own models
(``tasks/pouring/st5.yaml``: LWR with its default settings, built by ``tddp.load_task``):

1. **Held-out error per process** (x0→x1, x1→x2, x2→x3, x3→x4): the model learns the
   trial's first k episodes (k = 10, 30, 60, 90) through ``Model.update`` and predicts the
   episodes k+1…100 (``Model.predict``, mean only). The error is the RMSE per output
   dimension divided by that dimension's standard deviation over the trial's 100
   episodes (1 = no better than a constant), averaged over the output dimensions; the
   same for a constant prediction (the mean of the k training outputs), for comparison.
   And J at x1 from those models (``Task.evaluate``) against each held-out episode's
   total reward.
2. **Error on the true landscape's episodes**: the same models, learned from all 100
   episodes of the trial, predict each stage of the ~250 grid episodes of
   ``landscape.json`` from that episode's observed input stage (one step).
3. **J at x1 on the landscape's grid** (Fig. 10 on the true landscape's cells): J from the
   models learned from all 100 episodes, at rcv_x × pour_x of the grid, h_g and pour_z at
   the landscape's fixed values, averaged over its two receiver y; compared with the
   landscape's mean reward: Pearson correlation over the cells, the best pour_x per
   rcv_x and the slope of a line through them.

    python paper/why-st5/models.py     # writes models.json, models-errors.png/.svg,
                                         # models-surface.png/.svg (no simulation; ~1 min)
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import measures
import model_figures
import numpy as np
from landscape import FIG9, HERE, TASK, revision, save

import tddp
from tddp.experiments import paired_difference

KS = (10, 30, 60, 90)


def interval(values) -> dict:
    d = paired_difference(values, np.zeros(len(values)))
    return {"mean": d.mean, "low": d.low, "high": d.high, "n": d.count}


def paired(a, b) -> dict:
    """The mean paired difference a − b over trials, bootstrap 95 %, wins/losses."""
    d = paired_difference(a, b)
    return {"mean": d.mean, "low": d.low, "high": d.high, "wins": d.wins, "losses": d.losses}


def process_samples(task, db) -> list[tuple[str, np.ndarray, np.ndarray]]:
    out = []
    for process in task.graph.processes:
        x, y = db.samples(list(process.inputs), process.output, list(process.action_slices))
        out.append((process.context.name, x, y))
    return out


def nrmse(predicted: np.ndarray, actual: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """RMSE per output dimension over rows, divided by ``spread`` (nan where spread is 0)."""
    rmse = np.sqrt(np.mean((predicted - actual) ** 2, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(spread > 1e-9, rmse / spread, np.nan)


def unpushed(y_x2: np.ndarray) -> np.ndarray:
    """Rows of x2 states whose receiver had not moved more than 1 cm (measures.PUSH_LIMIT)."""
    return np.array([measures.displacement(row) <= measures.PUSH_LIMIT for row in y_x2], bool)


def trained(samples, count: int | None = None, clean: bool = False):
    """A fresh St5 task whose models have learned the first ``count`` samples (all: None);
    ``clean``: x1→x2 leaves out the episodes whose receiver was pushed (a controlled
    variation, not the task's model)."""
    task = tddp.load_task(TASK)
    for process, (_, x, y) in zip(task.graph.processes, samples, strict=True):
        n = len(x) if count is None else count
        x, y = x[:n], y[:n]
        if clean and process.output == "x2":
            keep = unpushed(y)
            x, y = x[keep], y[keep]
        process.model.update(x, y)
    return task


def held_out(samples, episodes) -> dict:
    """Per k: per-process normalised errors of LWR and of the constant; J vs reward."""
    out = {}
    for k in KS:
        task = trained(samples, k)
        clean = trained(samples, k, clean=True)
        row = {}
        for process, (name, x, y) in zip(task.graph.processes, samples, strict=True):
            spread = y.std(axis=0)
            predicted = process.model.predict(x[k:])[0]
            constant = np.tile(y[:k].mean(axis=0), (len(y) - k, 1))
            row[name] = {
                "lwr": nrmse(predicted, y[k:], spread).tolist(),
                "constant": nrmse(constant, y[k:], spread).tolist(),
            }
        # x2.pour_x_rel (= pour_x − rcv_x unless the receiver was pushed) on the unpushed
        # held-out episodes, in metres: the task's model and one that left out pushes
        _, x, y = samples[1]
        ok = unpushed(y[k:])
        for label, source in (("pour_x_rel_error", task), ("pour_x_rel_error_clean", clean)):
            predicted = source.graph.processes[1].model.predict(x[k:][ok])[0]
            error = np.abs(predicted[:, 3] - y[k:][ok, 3])
            row[label] = {"median": float(np.median(error)), "p90": float(np.percentile(error, 90))}
        row["pushed_in_training"] = int(np.sum(~unpushed(y[:k])))
        test = episodes[k:]
        reward = np.array([e["reward"] for e in test])
        spread = np.std([e["reward"] for e in episodes])

        # J from x1 through F1, F2, F3; from the observed x2 through F2, F3 (plus x2's own
        # observed reward); from the observed x3 through F3 alone (plus x2's reward)
        def from_x1(source, e):
            return source.evaluate(
                "x1",
                dict(zip(("rcv_x", "rcv_y", "h_g"), e["x1"], strict=True)),
                {"x1": dict(zip(("pour_x", "pour_z"), e["a1"], strict=True))},
            )

        evaluations = {
            "from_x1": [from_x1(task, e) for e in test],
            # x1→x2 learned without the pushed episodes (the controlled variation)
            "from_x1_clean": [from_x1(clean, e) for e in test],
            "from_x2": [task.evaluate("x2", e["x2"], {}) for e in test],
            "from_x3": [task.evaluate("x3", e["x3"], {}) for e in test],
        }
        r4 = reward - np.array([e["r2"] for e in test])
        row["J"] = {}
        for name, results in evaluations.items():
            j = np.array([r.value for r in results])
            if not name.startswith("from_x1"):
                j = j + np.array([e["r2"] for e in test])  # x2's reward, observed
            e4 = np.array([r.expected["x4"] for r in results])
            row["J"][name] = {
                "nrmse": float(np.sqrt(np.mean((j - reward) ** 2)) / spread),
                "pearson": float(np.corrcoef(j, reward)[0, 1]),
                # E[R4] alone against a_rcv − a_spill: the pour's outcome without the penalty
                "pearson_r4": float(np.corrcoef(e4, r4)[0, 1]),
            }
        out[str(k)] = row
    return out


def actions_of(cell: dict, stage: str) -> list[float]:
    """The action a landscape episode took at ``stage`` (none after x1)."""
    return {"x0": [cell["h_g"]], "x1": [cell["pour_x"], cell["pour_z"]]}.get(stage, [])


def on_landscape(task, cells, samples) -> dict:
    """One-step errors of the trained models on the landscape's episodes (their own
    observed inputs), normalised by the output's spread over the trial's 100 episodes."""
    out = {}
    for process, (_, _, trial_y) in zip(task.graph.processes, samples, strict=True):
        (source,) = process.inputs
        x = np.array([c["states"][source] + actions_of(c, source) for c in cells])
        y = np.array([c["states"][process.output] for c in cells])
        predicted = process.model.predict(x)[0]
        out[process.context.name] = nrmse(predicted, y, trial_y.std(axis=0)).tolist()
    return out


def surface(task, landscape) -> tuple[np.ndarray, dict]:
    """J at x1 on the landscape's grid (mean over its receiver y), and what x1→x2 predicts
    there: the median over the grid of |predicted x2.pour_x_rel − (pour_x − rcv_x)| (m;
    the true one is below 1 mm where the receiver is not pushed) and of E[R2], the
    predicted receiver penalty (the landscape's own median is in ``true_x2_reward``)."""
    grid, fixed = landscape["grid"], landscape["fixed"]
    rcv = [e["rcv_x"] for e in landscape["summary"]["per_rcv_x"]]
    values = np.zeros((len(rcv), len(grid["pour_x"])))
    offsets, penalties = [], []
    for i, x in enumerate(rcv):
        for j, p in enumerate(grid["pour_x"]):
            js = []
            for y in grid["rcv_y"]:
                result = task.evaluate(
                    "x1",
                    {"rcv_x": x, "rcv_y": y, "h_g": fixed["h_g"]},
                    {"x1": {"pour_x": p, "pour_z": fixed["pour_z"]}},
                )
                js.append(result.value)
                offsets.append(abs(result.beliefs["x2"][0][3] - (p - x)))
                penalties.append(result.expected["x2"])
            values[i, j] = np.mean(js)
    return values, {
        "pour_x_rel_error_median": float(np.median(offsets)),
        "x2_reward_median": float(np.median(penalties)),
    }


def compare(estimate: np.ndarray, truth: np.ndarray, rcv, pour) -> dict:
    best = [measures.best_x(pour, row) for row in estimate]
    line = measures.line_fit(rcv, best)
    step = float(np.diff(pour).max())
    below = np.asarray(pour)[None, :] <= np.asarray(rcv)[:, None]
    return {
        # a diagonal ridge: J's best pour_x rises with rcv_x (slope 0.5 … 1.5) and stays
        # within about one grid step of a line
        "diagonal": bool(0.5 <= line["slope"] <= 1.5 and line["residual_sd"] <= step),
        "pearson": float(np.corrcoef(estimate.ravel(), truth.ravel())[0, 1]),
        # the same over the cells with pour_x <= rcv_x: the side of the window away from
        # the cliff where the source lands on the receiver
        "pearson_below": float(np.corrcoef(estimate[below], truth[below])[0, 1]),
        "best_pour_x": best,
        "best_line": line,
        "true_reward_at_best": [
            float(truth[i, list(pour).index(b)]) for i, b in enumerate(best)
        ],  # what the landscape gives at J's best pour_x
    }


def summary_of(per_trial: list[dict]) -> dict:
    out: dict = {"held_out": {}, "on_landscape": {}}
    names = list(per_trial[0]["held_out"]["10"])
    for k in map(str, KS):
        out["held_out"][k] = {}
        for name in names:
            if name == "J":
                out["held_out"][k]["J"] = {
                    start: {
                        m: interval([t["held_out"][k]["J"][start][m] for t in per_trial])
                        for m in ("nrmse", "pearson", "pearson_r4")
                    }
                    for start in per_trial[0]["held_out"][k]["J"]
                }
                continue
            if name.startswith("pour_x_rel"):
                out["held_out"][k][name] = {
                    m: interval([t["held_out"][k][name][m] for t in per_trial])
                    for m in ("median", "p90")
                }
                continue
            if name == "pushed_in_training":
                out["held_out"][k][name] = interval([t["held_out"][k][name] for t in per_trial])
                continue
            entry = {}
            for model in ("lwr", "constant"):
                per_dim = np.array([t["held_out"][k][name][model] for t in per_trial])
                entry[model] = interval(np.nanmean(per_dim, axis=1))
                entry[f"{model}_per_dim"] = [
                    interval(col[np.isfinite(col)]) if np.isfinite(col).sum() > 1 else None
                    for col in per_dim.T
                ]
            out["held_out"][k][name] = entry
    for name in per_trial[0]["on_landscape"]:
        per_dim = np.array([t["on_landscape"][name] for t in per_trial])
        out["on_landscape"][name] = {
            "mean": interval(np.nanmean(per_dim, axis=1)),
            "per_dim": [interval(col) if np.all(np.isfinite(col)) else None for col in per_dim.T],
        }
    out["clean_minus_task"] = {}  # paired over trials: x1→x2 without pushes − the task's
    for k in map(str, KS):
        a = [t["held_out"][k]["J"]["from_x1_clean"]["pearson"] for t in per_trial]
        b = [t["held_out"][k]["J"]["from_x1"]["pearson"] for t in per_trial]
        out["clean_minus_task"][f"J_pearson_k{k}"] = paired(a, b)
    for metric in ("slope", "true_reward_at_best"):
        pick = {
            "slope": lambda t, key: t[key]["best_line"]["slope"],
            "true_reward_at_best": lambda t, key: float(np.mean(t[key]["true_reward_at_best"])),
        }[metric]
        out["clean_minus_task"][f"surface_{metric}"] = paired(
            [pick(t, "surface_clean") for t in per_trial], [pick(t, "surface") for t in per_trial]
        )
    for key in ("surface", "surface_clean"):
        out[key] = {
            "diagonal_trials": sum(t[key]["diagonal"] for t in per_trial),
            "pour_x_rel_error_median": interval(
                [t[key]["pour_x_rel_error_median"] for t in per_trial]
            ),
            "x2_reward_median": interval([t[key]["x2_reward_median"] for t in per_trial]),
            "pearson": interval([t[key]["pearson"] for t in per_trial]),
            "pearson_below": interval([t[key]["pearson_below"] for t in per_trial]),
            "slope": interval([t[key]["best_line"]["slope"] for t in per_trial]),
            "true_reward_at_best": interval(
                [np.mean(t[key]["true_reward_at_best"]) for t in per_trial]
            ),
        }
    return out


def main() -> int:
    began = time.perf_counter()
    landscape = json.loads((HERE / "landscape.json").read_text())
    truth = np.array([e["mean"] for e in landscape["summary"]["per_rcv_x"]])
    rcv = [e["rcv_x"] for e in landscape["summary"]["per_rcv_x"]]
    cells = landscape["cells"] + landscape.get("fine", [])
    per_trial = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = FIG9 / "St5-Sum-Grad"
        for trial in sorted(folder.iterdir(), key=lambda p: int(p.name)):
            path = measures.unpacked(trial / "db.sqlite.gz", Path(scratch) / trial.name)
            with tddp.Database(path, readonly=True) as db:
                task = tddp.load_task(TASK)
                samples = process_samples(task, db)
                episodes = []
                for row in db.episodes():
                    obs = db.observations(row.id)
                    r2 = task.graph.stages["x2"].reward.value(obs["x2"].state[None])
                    episodes.append({"x1": obs["x1"].state.tolist(),
                                     "a1": obs["x1"].action.tolist(),
                                     "x2": obs["x2"].state, "x3": obs["x3"].state,
                                     "r2": float(np.asarray(r2).reshape(-1)[0]),
                                     "reward": row.total_reward})  # fmt: skip
            full = trained(samples)
            values, diagnosis = surface(full, landscape)
            clean, clean_diagnosis = surface(trained(samples, clean=True), landscape)
            per_trial.append(
                {
                    "trial": int(trial.name),
                    "held_out": held_out(samples, episodes),
                    "on_landscape": on_landscape(full, cells, samples),
                    "surface_values": values.tolist(),
                    "surface": compare(values, truth, rcv, landscape["grid"]["pour_x"]) | diagnosis,
                    "surface_clean_values": clean.tolist(),
                    "surface_clean": compare(clean, truth, rcv, landscape["grid"]["pour_x"])
                    | clean_diagnosis,
                }
            )
            print(f"trial {trial.name}: {time.perf_counter() - began:.0f} s", flush=True)
    data = {
        "revision": revision(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "landscape_revision": landscape["revision"],
        "ks": list(KS),
        "trials": per_trial,
        "summary": summary_of(per_trial),
    }
    data["summary"]["true_x2_reward_median"] = float(
        np.median([c["stage_rewards"]["x2"] for c in landscape["cells"]])
    )
    data["wall_seconds"] = time.perf_counter() - began
    model_figures.draw(data, landscape)
    save(HERE / "models.json", data)
    print(json.dumps(data["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
