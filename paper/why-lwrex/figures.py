"""The figures of this folder, from the JSON the measurements wrote (no computation).

python paper/why-lwrex/figures.py     # mechanism.png/.svg (from mechanism.json),
                                        # chain-outliers.png/.svg (chain-outliers.json)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
plt.rcParams["svg.hashsalt"] = "why-lwrex"  # fixed element ids: the same data, the same SVG
OWN = {"Grad/Full": "full", "Grad/NoLWRex": "nolwrex"}
COLOURS = {"Grad/Full": "tab:blue", "Grad/NoLWRex": "tab:orange"}


def save(fig, stem: str) -> None:
    fig.savefig(HERE / f"{stem}.png", dpi=130, bbox_inches="tight")
    # no date in the SVG, so that drawing the same data again gives the same file
    fig.savefig(HERE / f"{stem}.svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)


def mechanism(data: dict, model_set: str = "Model-1") -> None:
    rows = [r for r in data["episodes"] if r["model_set"] == model_set]
    summary = data["summary"][model_set]
    fig, axes = plt.subplots(2, 2, figsize=(13, 10))
    axes = axes.ravel()
    # 1: the widening σ²/c² (largest over input dimensions), kept vs removed pushes
    ax = axes[0]
    labels, series = [], []
    for stage, process in (("x2", "x2→x3"), ("x3", "x3→x4")):
        for clean, tag in (("", "pushes kept"), ("_clean", "pushes removed")):
            values = [
                r[OWN[r["condition"]] + clean]["kernels"][stage]["widening_max"] for r in rows
            ]
            series.append(np.maximum(values, 1e-4))
            labels.append(f"{process}\n{tag}")
    ax.boxplot(series, whis=(5, 95), showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    ax.set_yscale("log")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_ylabel("input variance / kernel variance  σ²/c²  (max over dims)")
    ax.set_title("A1. Input Σ against the kernel widths")
    # 2: effective sample size with the improvement off / on
    ax = axes[1]
    labels, series = [], []
    for stage, process in (("x2", "x2→x3"), ("x3", "x3→x4")):
        for clean, tag in (("", "kept"), ("_clean", "removed")):
            for side in ("off", "on"):
                series.append(
                    [
                        r[OWN[r["condition"]] + clean]["kernels"][stage][f"n_eff_{side}"]
                        for r in rows
                    ]
                )
                labels.append(f"{process}\n{tag}, {side}")
    ax.boxplot(series, whis=(5, 95), showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7.5, rotation=45)
    ax.set_yscale("log")
    ax.set_ylabel("effective samples in the kernel  (Σw)²/Σw²")
    ax.set_title("A2. Kernels without / with the improvement")
    # 3: calibration, predicted J − obtained reward, per condition and model variant
    ax = axes[2]
    ticks, names = [], []
    for i, (label, suffix) in enumerate((("pushes kept", ""), ("pushes removed", "_clean"))):
        for j, condition in enumerate(OWN):
            variant = OWN[condition] + suffix
            bias = summary["conditions"][condition][variant]["calibration"]["total"]["bias"]
            x = 3 * i + j
            ax.errorbar(
                x,
                bias["mean"],
                yerr=[[bias["mean"] - bias["low"]], [bias["high"] - bias["mean"]]],
                fmt="o",
                color=COLOURS[condition],
                capsize=4,
            )
            ticks.append(x)
            names.append(f"{condition}\n{label}")
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xticks(ticks, names, fontsize=8)
    ax.set_ylabel("predicted J − obtained reward (reward units)")
    ax.set_title("A3. Optimism at the executed actions")
    # 4: where the executed pour_x lay against the true ridge
    ax = axes[3]
    bins = np.linspace(-0.6, 0.5, 23)
    for condition in OWN:
        offsets = [
            r["a1"][0] - (RIDGE[0] + RIDGE[1] * r["x1"][0])
            for r in rows
            if r["condition"] == condition
        ]
        ax.hist(
            offsets, bins=bins, histtype="step", lw=1.5, color=COLOURS[condition], label=condition
        )
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set_xlabel("executed pour_x − true ridge (m)")
    ax.set_ylabel("test episodes")
    ax.legend(fontsize=8)
    ax.set_title("A4. Executed actions (Model-1)")
    fig.suptitle(
        f"fig7 {model_set}, 20 trials × 10 test episodes per condition, each condition's "
        "models at its executed actions\nboxes: quartiles, whiskers 5–95 %; bars: "
        "bootstrap 95 % over trials"
    )
    fig.tight_layout()
    save(fig, "mechanism")


#: The true landscape's ridge (paper/why-st5, A): best pour_x = −0.217 + 1.03 rcv_x (m)
RIDGE = (-0.217, 1.03)


def chain(data: dict, stem: str) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ticks, names = [], []
    for i, (samples, block) in enumerate(data["results"].items()):
        for j, variant in enumerate(("clean", "outliers")):
            d = block["summary"][f"NoLWRex - Full, {variant}"]
            x = 3 * i + j
            ax.errorbar(
                x,
                d["mean"],
                yerr=[[d["mean"] - d["low"]], [d["high"] - d["mean"]]],
                fmt="o",
                color="tab:green" if variant == "clean" else "tab:red",
                capsize=4,
            )
            ticks.append(x)
            names.append(
                f"{samples} episodes\n{'no outliers' if variant == 'clean' else 'outliers'}"
            )
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_xticks(ticks, names, fontsize=8)
    ax.set_ylabel("true J: Grad/NoLWRex − Grad/Full (mean, 95 % CI)")
    ax.set_title(
        f"C. Chain, {data['seeds']} seeds, {100 * data['fraction']:g} % of x1→x2 outputs "
        f"± {data['factor']:g} SD"
    )
    save(fig, stem)


def surface(data: dict) -> None:
    rows = data["episodes"]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    bins = np.linspace(-0.8, 0.6, 29)
    styles = {
        "full": ("tab:blue", "-", "improvement on, pushes kept"),
        "nolwrex": ("tab:orange", "-", "improvement off, pushes kept"),
        "full_clean": ("tab:blue", ":", "improvement on, pushes removed"),
        "nolwrex_clean": ("tab:orange", ":", "improvement off, pushes removed"),
    }
    for variant, (colour, style, label) in styles.items():
        offsets = [r[variant]["best_offset"] for r in rows]
        ax.hist(offsets, bins=bins, histtype="step", lw=1.6, ls=style, color=colour, label=label)
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set_xlabel("pour_x of J's maximum − true ridge (m)")
    ax.set_ylabel("test start states (of 200)")
    ax.set_title("J at x1 over pour_x (Grad/Full's x1 and pour_z), fig7 Model-1")
    ax.legend(fontsize=8)
    save(fig, "surface")


def simulated(data: dict) -> None:
    summary = data["summary"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, (ax, what) in enumerate(zip(axes, ("score", "failure_rate"), strict=True)):
        for i, pushes in enumerate(("kept", "removed")):
            for j, condition in enumerate(OWN):
                cell = summary["cells"][f"{condition.replace('/', '-')}-{pushes}"]
                value = cell[what]["mean"] if what == "score" else cell[what]["rate"]
                low, high = cell[what]["low"], cell[what]["high"]
                ax.errorbar(
                    3 * i + j,
                    value,
                    yerr=[[value - low], [high - value]],
                    fmt="o",
                    color=COLOURS[condition],
                    capsize=4,
                    label=condition if i == 0 else None,
                )
        ax.set_xticks(
            [0.5, 3.5], ["pushed episodes kept\n(fig7's episodes)", "pushed episodes removed"]
        )
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_ylabel(
            "score: mean reward per trial (reward units)"
            if k == 0
            else "failure rate (reward < 0), Wilson 95 %"
        )
        ax.legend(fontsize=8)
    n = len(summary["trials"])
    fig.suptitle(f"B. Model-1 on the simulator, {n} trials × 10 test episodes per cell")
    fig.tight_layout()
    save(fig, "simulated")


def main() -> int:
    made = []
    path = HERE / "simulated.json"
    if path.exists() and "summary" in json.loads(path.read_text()):
        simulated(json.loads(path.read_text()))
        made.append("simulated")
    if (HERE / "surface.json").exists():
        surface(json.loads((HERE / "surface.json").read_text()))
        made.append("surface")
    if (HERE / "mechanism.json").exists():
        mechanism(json.loads((HERE / "mechanism.json").read_text()))
        made.append("mechanism")
    for path in sorted(HERE.glob("chain-outliers*.json")):
        if path.stem.endswith("-quick"):
            continue
        chain(json.loads(path.read_text()), path.stem)
        made.append(path.stem)
    print("wrote", ", ".join(f"{m}.png/.svg" for m in made))
    return 0


if __name__ == "__main__":
    sys.exit(main())
