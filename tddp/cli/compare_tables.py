"""The tables `tddp compare` prints: comparison rows and episodes-to-reach rows, as rich
tables or Markdown (docs/results.md's tables are the Markdown ones)."""

from __future__ import annotations

import math

from rich.table import Table

from tddp.cli.common import console


def reach_table(name, rows, level, window, baseline, markdown) -> None:
    """`tddp compare --reach`: episodes to reach ``level`` per condition (rich or Markdown)."""
    from tddp.experiments.reach import median_text

    def signed(value: float) -> str:
        return f"{value:+.1f}"

    head = [
        "condition",
        "trials",
        "reached [Wilson 95 %]",
        "median episodes",
        f"paired Δ episodes from {baseline} [95 % bootstrap]",
        "earlier/later",
    ]
    lines = []
    for row in rows:
        reached = (
            f"{row['reached']}/{row['trials']} [{100 * row['reached_low']:.0f} %, "
            f"{100 * row['reached_high']:.0f} %]"
        )
        difference = later = ""
        if row.get("baseline"):
            difference = _with_interval(row, signed)
            later = f"{row['earlier']}/{row['later']}"
        lines.append([row["condition"], str(row["trials"]), reached, median_text(row)])
        lines[-1] += [difference, later]
    meaning = (
        f"a trial reaches {level:g} at the first episode whose mean reward over its last "
        f"{window} episodes is at least {level:g}; a trial that never does counts as "
        f"{rows[0]['episodes'] + 1 if rows else 'N + 1'} episodes (so differences are "
        "conservative); paired by trial, bootstrap interval"
    )
    if markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for cells in lines:
            print("| " + " | ".join(cells) + " |")
        print(f"\n{meaning[0].upper()}{meaning[1:]}.")
        return
    table = Table(
        *head,
        title=f"experiment {name}: episodes to reach a reward of {level:g}",
        caption=meaning,
    )
    for cells in lines:
        table.add_row(*cells)
    console().print(table)


def markdown_table(rows, baseline: str, judged: str | None) -> str:
    """comparison rows as a Markdown table (numbers to 3 decimals, rates in per cent)."""

    def signed(value: float) -> str:
        return f"{value:+.3f}" if math.isfinite(value) else "-"

    offline = any(row["model_set"] for row in rows)
    head = ["condition", *(["model set"] if offline else []), "trials"]
    head += [
        f"score{f' ({judged})' if judged else ''}, mean ± SE",
        f"paired Δ from {baseline} [95 % bootstrap]",
        "wins/losses",
        "failure rate [Wilson 95 %]",
        "plan s / episode",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        difference, wins = paired_cells(row, signed)
        rate = (
            f"{row['failures']}/{row['episodes']} [{100 * row['failure_low']:.0f} %, "
            f"{100 * row['failure_high']:.0f} %]"
            if row["episodes"]
            else "-"
        )
        cells = [row["condition"], *([row["model_set"]] if offline else []), str(row["trials"])]
        cells += [
            f"{signed(row['mean_score'])} ± {row['se_score']:.3f}"
            if math.isfinite(row["se_score"])
            else signed(row["mean_score"]),
            difference,
            wins,
            rate,
            f"{row['plan_seconds']:.3f}" if math.isfinite(row["plan_seconds"]) else "-",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def paired_cells(row, fmt) -> tuple[str, str]:
    """A comparison row's paired difference "mean [low, high]" and "wins/losses" (empty
    for the baseline's own row), its numbers written by ``fmt``."""
    if not row.get("baseline"):
        return "", ""
    return _with_interval(row, fmt), f"{row['wins']}/{row['losses']}"


def _with_interval(row, fmt) -> str:
    """A paired difference as "mean [low, high]", or as "mean (no interval: 2 trials)"
    where the row gives none (fewer than `MIN_PAIRS` paired trials)."""
    low, high = row["difference_low"], row["difference_high"]
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"{fmt(row['difference'])} (no interval: {row['paired_trials']} trials)"
    return f"{fmt(row['difference'])} [{fmt(low)}, {fmt(high)}]"
