"""The revision a trial was run at, and the rule that conditions are compared at one.

A trial's result.json records the tddp checkout's git revision (``+dirty`` with
uncommitted changes) or, outside a checkout, null; its revision is then the installed
tddp version (``tddp 0.1.0``). Trials of different revisions may differ by more than the
conditions do, so comparing them is refused unless asked for, with the mix named.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from tddp.core.errors import TddpError

#: The command-line flag that accepts trials of several revisions.
MIXED_FLAG = "--allow-mixed-revisions"


def revision_of(result: Mapping[str, Any]) -> str:
    """The revision a trial ran at: its git revision, else its tddp version."""
    git = result.get("git")
    if git:
        return str(git)
    version = (result.get("versions") or {}).get("tddp")
    return f"tddp {version}" if version else "unknown"


def short(revision: str) -> str:
    """A git revision cut to 12 hex digits (``+dirty`` kept); anything else as it is."""
    head, plus, rest = revision.partition("+")
    if len(head) == 40 and all(c in "0123456789abcdef" for c in head):
        return head[:12] + plus + rest
    return revision


def revision_mix(results: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, int]]:
    """revision -> condition -> trials run at it, revisions in order of first appearance."""
    mix: dict[str, dict[str, int]] = {}
    for result in results:
        per = mix.setdefault(revision_of(result), {})
        per[result["condition"]] = per.get(result["condition"], 0) + 1
    return mix


def describe(mix: Mapping[str, Mapping[str, int]]) -> str:
    """``rev A: Grad/Full 20, Grad/Light 3; rev B: Grad/Light 17`` (revision mix)."""
    return "; ".join(
        f"{revision}: " + ", ".join(f"{c} {n}" for c, n in per.items())
        for revision, per in mix.items()
    )


def check_revisions(
    results: Iterable[Mapping[str, Any]], allow_mixed: bool = False, where: str = "the results"
) -> list[str]:
    """The revisions of ``results``; a `TddpError` naming the mix when there are several
    and ``allow_mixed`` is false."""
    mix = revision_mix(results)
    if len(mix) > 1 and not allow_mixed:
        raise TddpError(
            f"{where} hold trials run at {len(mix)} revisions ({describe(mix)}); conditions "
            f"are compared at one revision: re-run the trials of the others, or pass "
            f"{MIXED_FLAG} (allow_mixed_revisions=True) to compare them anyway"
        )
    return list(mix)
