"""What the commands on results folders take from their arguments and give back.

``--trials`` (numbers and ranges, tested against the trials a folder has, never
expanded), ``--episodes`` (a window of episodes), and the conditions of an experiment
whose every episode failed (so that ``tddp experiment`` can say so and exit 1).
"""

from __future__ import annotations

from pathlib import Path

from tddp.core.errors import TddpError


def episodes_of(node) -> list[dict]:
    """Every episode record of a trial's result (on-line: ``episodes``; off-line: those of
    each model set's test episodes)."""
    if isinstance(node, dict):
        listed = node.get("episodes")
        found = [e for e in listed if isinstance(e, dict)] if isinstance(listed, list) else []
        for key, value in node.items():
            if key != "episodes" and isinstance(value, dict | list):
                found += episodes_of(value)
        return found
    if isinstance(node, list):
        return [e for item in node for e in episodes_of(item)]
    return []


def unscored(results) -> dict[str, str]:
    """The conditions whose every episode failed, each with the first failure's reason."""
    episodes: dict[str, list[dict]] = {}
    for result in results:
        episodes.setdefault(result["condition"], []).extend(episodes_of(result))
    return {
        condition: next((str(e.get("reason")) for e in found if e.get("reason")), "no reason")
        for condition, found in episodes.items()
        if found and all(e.get("status") == "failed" for e in found)
    }


def surface_trials(ranges, directory: Path):
    """plot --trials: the complete trials of ``directory`` that ``ranges`` name."""
    if ranges == "all":
        return "all"
    present = {
        int(path.parent.name)
        for path in directory.glob("trials/*/*/result.json")
        if path.parent.name.isdigit()
    }
    if not present:  # not a results folder, or nothing complete: plot_results says which
        return [ranges[0][0]]
    chosen = chosen_trials(ranges, present)
    if not chosen:
        raise TddpError(f"--trials: no complete trial of {directory} has one of the numbers given")
    return chosen


def window_arg(text: str) -> tuple[int, int]:
    """--episodes: FIRST-LAST, 1-based and inclusive."""
    first, sep, last = text.partition("-")
    try:
        window = (int(first), int(last if sep else first))
    except ValueError:
        raise TddpError(f"--episodes must be FIRST-LAST (e.g. 21-30), got {text!r}") from None
    if not 1 <= window[0] <= window[1]:
        raise TddpError(f"--episodes {text!r}: need 1 <= FIRST <= LAST")
    return window


def trials_arg(text: str) -> list[tuple[int, int]] | str:
    """--trials: ``all``, or trial numbers and ranges FIRST-LAST separated by commas.

    The ranges are kept as (FIRST, LAST) pairs and tested against the trials a folder
    has (`chosen_trials`), never expanded: ``0-99999999999`` costs what ``0-1`` does.
    """
    if text.strip() == "all":
        return "all"
    ranges: list[tuple[int, int]] = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if part:
                first, sep, last = part.partition("-")
                ranges.append((int(first), int(last if sep else first)))
    except ValueError:
        raise TddpError(
            f"--trials must be all or numbers and ranges separated by commas (e.g. 0,1,2 "
            f"or 0-7), got {text[:80]!r}"
        ) from None
    if not ranges or min(first for first, _ in ranges) < 0:
        raise TddpError(f"--trials must name trials 0, 1, ... or be all, got {text[:80]!r}")
    for first, last in ranges:
        if first > last:
            raise TddpError(
                f"--trials must name trials 0, 1, ...: the range {first}-{last} is empty "
                "(FIRST > LAST)"
            )
    return ranges


def chosen_trials(ranges: list[tuple[int, int]], present) -> list[int]:
    """The trial numbers of ``present`` that ``ranges`` name, in the order named, once."""
    have, out = sorted(set(present)), {}
    for first, last in ranges:
        out.update(dict.fromkeys(n for n in have if first <= n <= last))
    return list(out)


def only_trials(order, results, chosen, directory):
    """compare --trials: keep the chosen trial numbers of every condition."""
    if chosen == "all":
        return order, results
    wanted = set(chosen_trials(chosen, (int(r["trial"]) for r in results)))
    kept = [r for r in results if int(r["trial"]) in wanted]
    if not kept:
        raise TddpError(f"--trials: no complete trial of {directory} has one of the numbers given")
    present = {r["condition"] for r in kept}
    return [c for c in order if c in present], kept
