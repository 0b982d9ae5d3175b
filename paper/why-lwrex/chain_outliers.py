"""C. The synthetic chain of ``bench/plan.py`` with heavy-tailed outliers in one process.

The chain's true functions and its task are ``lwrex_chain.py`` and ``chain.yaml``, a copy of
``bench/plan.py``'s; the random training episodes are drawn as that script draws them and
the two conditions are its Grad/Full and Grad/NoLWRex. Each seed learns its own models
from its own random episodes (``--separate-models`` there: seed s learns from the
episodes of generator seed s + 1). The outliers: in a random
``--fraction`` of the training episodes, x1→x2's training *outputs* are shifted by
``--factor`` times the outputs' SD in every dimension, random signs
(``lwrex_measures.outliers``), as the pushed episodes put x2 far away on pouring. The other
processes, the database's rewards and its x2 states are those of the true chain; only
x1→x2's samples are corrupted.

For every seed and model size, Grad/Full and Grad/NoLWRex plan from the chain's start
with and without the outliers (the same episodes, the same planner seed), and each plan
is scored on the true functions. At each plan's actions the input Σ of x2→x3 and x3→x4
is set against their kernel widths, as ``mechanism.py`` does on pouring. Reported:
NoLWRex − Full in true J, paired over seeds [bootstrap 95 %], with and without the
outliers, and the difference of the two (the outliers' effect on the gap).

    python paper/why-lwrex/chain_outliers.py            # 60 seeds, 90 and 30 episodes (~5 min)
    python paper/why-lwrex/chain_outliers.py --quick    # 6 seeds: chain-outliers-quick.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import lwrex_chain as chain
import lwrex_measures as measures
import numpy as np

from tddp.experiments import paired_difference

HERE = Path(__file__).resolve().parent
CONDITIONS = ("Grad/Full", "Grad/NoLWRex")
VARIANTS = ("clean", "outliers")


def revision() -> str:
    return subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
    ).stdout.strip()


def learned(samples: int, expectation: bool, seed: int, fraction: float, factor: float):
    """``bench/plan.py``'s ``learned_task`` (same draws for the same seed), with x1→x2's
    training outputs of a ``fraction`` of the episodes made outliers. Returns (task,
    database, rows made outliers)."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(0, 1, (samples, 2))
    a0 = rng.uniform(0, 1, (samples, 1))
    a1 = np.stack([rng.uniform(-1, 1, samples), rng.uniform(0, 1, samples)], 1)
    xs = chain.true_rollout(x0, a0, a1)
    xs = [xs[0]] + [x + rng.normal(0, 0.005, x.shape) for x in xs[1:]]  # sensor noise
    task = chain.task(expectation)
    inputs = [np.hstack([xs[0], a0]), np.hstack([xs[1], a1]), xs[2], xs[3]]
    outputs = list(xs[1:])
    corrupt = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7,)))
    outputs[1], rows = measures.outliers(outputs[1], fraction, factor, corrupt)
    for process, x_in, x_out in zip(task.graph.processes, inputs, outputs, strict=True):
        process.model.update(x_in, x_out)
    database = chain.Episodes(xs, {"x0": a0, "x1": a1}, chain.true_reward(xs[2], xs[4]))
    return task, database, rows


def kernels(task, actions) -> dict:
    """At the plan's actions, from the chain's start: per process fed by an uncertain
    stage (x2→x3, x3→x4), the largest widening σ_d²/c_k² and the kernels' effective
    sample size with the improvement off and on (as ``mechanism.kernels_at``)."""
    evaluation = task.evaluate("x0", chain.START, actions)
    out = {}
    for process in task.graph.processes:
        (source,) = process.inputs
        if source not in ("x2", "x3"):
            continue
        model = process.model
        inputs, _ = model.samples
        scale, width_sq = model.input_scale, model.kernel_widths**2
        mean, cov = evaluation.beliefs[source]
        variance = np.diagonal(cov) / scale**2
        query, xi = mean / scale, inputs / scale
        off = measures.kernel_weights(query, np.zeros_like(variance), xi, width_sq)
        on = measures.kernel_weights(query, variance, xi, width_sq)
        out[source] = {
            "widening_max": float(measures.widening(variance, width_sq, off).max()),
            "n_eff_off": measures.effective_samples(off),
            "n_eff_on": measures.effective_samples(on),
        }
    return out


def run(seeds: int, sizes: list[int], fraction: float, factor: float) -> dict:
    block = {"plugin": "gd"}
    out = {}
    for samples in sizes:
        raw = {f"{c} {v}": {"true_j": [], "predicted_j": []} for c in CONDITIONS for v in VARIANTS}
        for seed in range(seeds):
            for variant in VARIANTS:
                share = fraction if variant == "outliers" else 0.0
                for condition in CONDITIONS:
                    expectation = condition == "Grad/Full"
                    task, database, _ = learned(samples, expectation, seed + 1, share, factor)
                    planner = task.planner(block)
                    result = task.plan(
                        "x0", chain.START, database=database, seed=seed, planner=planner
                    )
                    entry = raw[f"{condition} {variant}"]
                    entry["true_j"].append(float(chain.true_j(chain.START, result.vector)[0]))
                    entry["predicted_j"].append(float(result.value))
                    entry.setdefault("kernels", []).append(kernels(task, result.actions))
            print(f"  {samples} episodes, seed {seed} done", file=sys.stderr, flush=True)
        summary = {}
        for variant in VARIANTS:
            full = np.array(raw[f"Grad/Full {variant}"]["true_j"])
            nolwrex = np.array(raw[f"Grad/NoLWRex {variant}"]["true_j"])
            summary[f"NoLWRex - Full, {variant}"] = described(paired_difference(nolwrex, full))
            for condition in CONDITIONS:
                entry = raw[f"{condition} {variant}"]
                bias = np.array(entry["predicted_j"]) - np.array(entry["true_j"])
                summary[f"{condition} {variant}"] = {
                    "true_j": float(np.mean(entry["true_j"])),
                    "kernels": {
                        stage: {
                            name: measures.quartiles([k[stage][name] for k in entry["kernels"]])
                            for name in ("widening_max", "n_eff_off", "n_eff_on")
                        }
                        for stage in ("x2", "x3")
                    },
                    "predicted_minus_true": described(paired_difference(bias, np.zeros(seeds))),
                }
        gap = {
            v: np.array(raw[f"Grad/NoLWRex {v}"]["true_j"])
            - np.array(raw[f"Grad/Full {v}"]["true_j"])
            for v in VARIANTS
        }
        summary["(NoLWRex - Full) with outliers - without"] = described(
            paired_difference(gap["outliers"], gap["clean"])
        )
        out[str(samples)] = {"runs": raw, "summary": summary}
    return out


def described(d) -> dict:
    return {
        "mean": d.mean,
        "low": d.low,
        "high": d.high,
        "wins": d.wins,
        "losses": d.losses,
        "ties": d.ties,
        "n": d.count,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="6 seeds")
    parser.add_argument("--seeds", type=int, default=60)
    parser.add_argument("--samples", type=int, nargs="+", default=[90, 30])
    parser.add_argument("--fraction", type=float, default=0.07)
    parser.add_argument("--factor", type=float, default=20.0)
    args = parser.parse_args(argv)
    began = time.perf_counter()
    seeds = 6 if args.quick else args.seeds
    results = run(seeds, args.samples, args.fraction, args.factor)
    out = {
        "revision": revision(),
        "command": " ".join(["python", *sys.argv]),
        "seeds": seeds,
        "fraction": args.fraction,
        "factor": args.factor,
        "results": results,
        "seconds": time.perf_counter() - began,
    }
    suffix = "-quick" if args.quick else ""
    tag = (
        ""
        if (args.fraction, args.factor) == (0.07, 20.0)
        else f"-f{args.fraction:g}-x{args.factor:g}"
    )
    path = HERE / f"chain-outliers{tag}{suffix}.json"
    path.write_text(json.dumps(out, indent=1))
    for samples, block in results.items():
        print(
            f"{samples} episodes, {seeds} seeds, outliers {args.fraction:g} × {args.factor:g} SD:"
        )
        for name, value in block["summary"].items():
            if "mean" in value:
                print(
                    f"  {name}: {value['mean']:+.4f} [{value['low']:+.4f}, "
                    f"{value['high']:+.4f}] {value['wins']}/{value['losses']}"
                )
            else:
                p = value["predicted_minus_true"]
                print(
                    f"  {name}: true J {value['true_j']:.4f}, predicted − true "
                    f"{p['mean']:+.4f} [{p['low']:+.4f}, {p['high']:+.4f}]"
                )
    print(f"wrote {path} ({out['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
