"""Which St5 model is the bottleneck: LWR's prediction errors, and J at x1 against the truth.

For each of the 10 St5 trials of ``results/fig9``, with the St5 task's own models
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

    python results/why-st5/models.py     # writes models.json, models-errors.png/.svg,
                                         # models-surface.png/.svg (no simulation; ~1 min)
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import measures  # noqa: E402
import numpy as np  # noqa: E402
from landscape import FIG9, HERE, TASK, revision, save  # noqa: E402

import tddp  # noqa: E402
from tddp.experiments.statistics import paired_difference  # noqa: E402

KS = (10, 30, 60, 90)


def interval(values) -> dict:
    d = paired_difference(values, np.zeros(len(values)))
    return {"mean": d.mean, "low": d.low, "high": d.high, "n": d.count}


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


def j_at_x1(task, rcv_x, rcv_y, h_g, pour_x, pour_z) -> float:
    return task.evaluate(
        "x1",
        {"rcv_x": rcv_x, "rcv_y": rcv_y, "h_g": h_g},
        {"x1": {"pour_x": pour_x, "pour_z": pour_z}},
    ).value


def held_out(samples, episodes) -> dict:
    """Per k: per-process normalised errors of LWR and of the constant; J vs reward."""
    out = {}
    for k in KS:
        task = trained(samples, k)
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
        for label, source in (
            ("pour_x_rel_error", task),
            ("pour_x_rel_error_clean", trained(samples, k, clean=True)),
        ):
            predicted = source.graph.processes[1].model.predict(x[k:][ok])[0]
            error = np.abs(predicted[:, 3] - y[k:][ok, 3])
            row[label] = {"median": float(np.median(error)), "p90": float(np.percentile(error, 90))}
        row["pushed_in_training"] = int(np.sum(~unpushed(y[:k])))
        test = episodes[k:]
        j = np.array([j_at_x1(task, *e["x1"], *e["a1"]) for e in test])
        reward = np.array([e["reward"] for e in test])
        row["J"] = {
            "nrmse": float(
                np.sqrt(np.mean((j - reward) ** 2)) / np.std([e["reward"] for e in episodes])
            ),
            "pearson": float(np.corrcoef(j, reward)[0, 1]),
        }
        out[str(k)] = row
    return out


def actions_of(cell: dict, stage: str) -> list[float]:
    """The action a landscape episode took at ``stage`` (none after x1)."""
    return {"x0": [cell["h_g"]], "x1": [cell["pour_x"], cell["pour_z"]]}.get(stage, [])


def on_landscape(task, cells) -> dict:
    """One-step errors of the trained models on the landscape's episodes (their own
    observed inputs), normalised by the landscape outputs' spread."""
    out = {}
    for process in task.graph.processes:
        (source,) = process.inputs
        x = np.array([c["states"][source] + actions_of(c, source) for c in cells])
        y = np.array([c["states"][process.output] for c in cells])
        predicted = process.model.predict(x)[0]
        out[process.context.name] = nrmse(predicted, y, y.std(axis=0)).tolist()
    return out


def surface(task, landscape) -> np.ndarray:
    grid, fixed = landscape["grid"], landscape["fixed"]
    rcv = [e["rcv_x"] for e in landscape["summary"]["per_rcv_x"]]
    values = np.zeros((len(rcv), len(grid["pour_x"])))
    for i, x in enumerate(rcv):
        for j, p in enumerate(grid["pour_x"]):
            values[i, j] = np.mean(
                [j_at_x1(task, x, y, fixed["h_g"], p, fixed["pour_z"]) for y in grid["rcv_y"]]
            )
    return values


def compare(estimate: np.ndarray, truth: np.ndarray, rcv, pour) -> dict:
    best = [measures.best_x(pour, row) for row in estimate]
    return {
        "pearson": float(np.corrcoef(estimate.ravel(), truth.ravel())[0, 1]),
        "best_pour_x": best,
        "best_line": measures.line_fit(rcv, best),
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
                    m: interval([t["held_out"][k]["J"][m] for t in per_trial])
                    for m in ("nrmse", "pearson")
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
    for key in ("surface", "surface_clean"):
        out[key] = {
            "pearson": interval([t[key]["pearson"] for t in per_trial]),
            "slope": interval([t[key]["best_line"]["slope"] for t in per_trial]),
            "true_reward_at_best": interval(
                [np.mean(t[key]["true_reward_at_best"]) for t in per_trial]
            ),
        }
    return out


def figures(data: dict, landscape: dict) -> None:
    summary = data["summary"]
    names = [n for n in summary["held_out"]["10"] if "->" in n]
    fig, axes = plt.subplots(1, len(names) + 1, figsize=(4 * (len(names) + 1), 3.8),
                             sharey=True, layout="constrained")  # fmt: skip
    for axis, name in zip(axes, [*names, "J"], strict=True):
        for model, colour in (("lwr", "C0"), ("constant", "C7")):
            if name == "J" and model == "constant":
                continue
            rows = [summary["held_out"][str(k)][name] for k in KS]
            rows = [r["nrmse"] if name == "J" else r[model] for r in rows]
            mean = np.array([r["mean"] for r in rows])
            err = np.array([[r["mean"] - r["low"], r["high"] - r["mean"]] for r in rows]).T
            label = "LWR" if model == "lwr" else "constant (training mean)"
            axis.errorbar(KS, mean, yerr=err, marker="o", color=colour, capsize=3,
                          label=label if name != "J" else "J at x1 vs total reward")  # fmt: skip
        axis.axhline(1.0, color="k", lw=0.6, ls=":")
        axis.set_title(name if name != "J" else "J at x1 (the chain)", fontsize="medium")
        axis.set_xlabel("training episodes k (tested on k+1…100)")
        axis.legend(fontsize="x-small")
    axes[0].set_ylabel("RMSE / output's SD over the trial (mean over dims)")
    fig.suptitle("St5 LWR held-out error per process, mean over 10 trials, bootstrap 95 %",
                 fontsize="medium")  # fmt: skip
    for suffix in (".png", ".svg"):
        fig.savefig(HERE / f"models-errors{suffix}", dpi=120)
    plt.close(fig)

    rcv = np.array([e["rcv_x"] for e in landscape["summary"]["per_rcv_x"]])
    pour = np.array(landscape["grid"]["pour_x"])
    truth = np.array([e["mean"] for e in landscape["summary"]["per_rcv_x"]])
    panels = [("true mean reward (landscape.json)", truth, landscape["summary"]["best_line"])]
    mean_j = np.mean([np.array(t["surface_values"]) for t in data["trials"]], axis=0)
    panels.append(("J at x1, mean over the 10 trials", mean_j, None))
    first = data["trials"][0]
    panels.append((f"J at x1, trial {first['trial']}", np.array(first["surface_values"]), None))
    clean_j = np.mean([np.array(t["surface_clean_values"]) for t in data["trials"]], axis=0)
    panels.append(("J, x1→x2 without pushed episodes,\nmean over the 10 trials", clean_j, None))
    low = min(float(p[1].min()) for p in panels)
    high = max(float(p[1].max()) for p in panels)
    levels = np.linspace(low, high, 21)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels), 4.2), sharey=True,
                             layout="constrained")  # fmt: skip
    for axis, (title, values, _) in zip(axes, panels, strict=True):
        mesh = axis.contourf(rcv, pour, values.T, levels=levels, cmap="viridis")
        best = [measures.best_x(pour, row) for row in values]
        axis.plot(rcv, best, "w^", ms=5, label="best pour_x per rcv_x")
        axis.plot(rcv, landscape["summary"]["best_line"]["intercept"]
                  + landscape["summary"]["best_line"]["slope"] * rcv, "r--", lw=0.9,
                  label="true best (line fit)")  # fmt: skip
        axis.set_title(title, fontsize="medium")
        axis.set_xlabel("receiver x at x1, rcv_x [m]")
    axes[0].set_ylabel("pouring x, pour_x [m]")
    axes[0].legend(fontsize="x-small", loc="upper left")
    fixed = landscape["fixed"]
    fig.colorbar(mesh, ax=axes, label="reward / J (one scale)")
    fig.suptitle(f"True St5 landscape and learned J at x1 (h_g {fixed['h_g']} m, pour_z "
                 f"{fixed['pour_z']} m, rcv_y ±0.05 m averaged)", fontsize="medium")  # fmt: skip
    for suffix in (".png", ".svg"):
        fig.savefig(HERE / f"models-surface{suffix}", dpi=120)
    plt.close(fig)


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
                    episodes.append({"x1": obs["x1"].state.tolist(),
                                     "a1": obs["x1"].action.tolist(),
                                     "reward": row.total_reward})  # fmt: skip
            full = trained(samples)
            values = surface(full, landscape)
            clean = surface(trained(samples, clean=True), landscape)
            per_trial.append(
                {
                    "trial": int(trial.name),
                    "held_out": held_out(samples, episodes),
                    "on_landscape": on_landscape(full, cells),
                    "surface_values": values.tolist(),
                    "surface": compare(values, truth, rcv, landscape["grid"]["pour_x"]),
                    "surface_clean_values": clean.tolist(),
                    "surface_clean": compare(clean, truth, rcv, landscape["grid"]["pour_x"]),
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
    data["wall_seconds"] = time.perf_counter() - began
    figures(data, landscape)
    save(HERE / "models.json", data)
    print(json.dumps(data["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
