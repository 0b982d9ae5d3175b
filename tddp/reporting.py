"""Progress and reward summaries for people: the one place that formats them.

The learning loop's episode progress, the experiment's trial progress and the reward
summaries that the loop, the experiment's summary.csv and the command line print are
all here. A rich progress bar is drawn on a terminal and plain log lines are written
otherwise; rich is imported only here and in the command line. This module imports
nothing of tddp, so that every layer may report through it (docs/architecture.md).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

#: How many of the latest episodes the "last 10" figures average.
RECENT = 10


@dataclass(frozen=True)
class RewardSummary:
    """Count, mean, minimum, maximum and mean of the last ``RECENT`` of some rewards.

    Every figure but ``count`` is NaN when there is no reward.
    """

    count: int
    mean: float
    min: float
    max: float
    last10: float

    @classmethod
    def of(cls, rewards: Iterable[float | None]) -> RewardSummary:
        """The summary of ``rewards`` in episode order; ``None`` (failed episodes) is left out."""
        values = [float(r) for r in rewards if r is not None]
        if not values:
            return cls(0, math.nan, math.nan, math.nan, math.nan)
        return cls(
            len(values),
            float(np.mean(values)),
            float(min(values)),
            float(max(values)),
            float(np.mean(values[-RECENT:])),
        )


#: What a trial's score is, where one is printed (tddp.experiments.summary.trial_score).
SCORE_MEANING = {
    "online": "score = a trial's mean total reward over its last 10 episodes",
    "offline": "score = a trial's mean total reward over its test episodes of the model set",
}


def reward_scale(best: float | None) -> str:
    """One line on what a total reward means: higher is better, and the best possible."""
    if best is None:
        return "total reward per episode: higher is better (the task declares no best value)"
    return f"total reward per episode: higher is better, best possible {best:.4g}"


def window(count: int, first: bool, size: int = RECENT) -> str:
    """The episodes (1-based, inclusive) a first/last window of ``size`` covers in ``count``."""
    if count == 0:
        return "-"
    low, high = (1, min(size, count)) if first else (max(1, count - size + 1), count)
    return f"{low}-{high}"


def number(value: float, empty: str = "-") -> str:
    """``value`` to 4 significant digits, or ``empty`` for NaN."""
    return empty if value is None or not math.isfinite(value) else f"{value:.4g}"


def mode_of(progress: bool | None) -> str:
    """``"bar"``, ``"log"`` or ``"none"``: ``None`` is a bar on a terminal, else log lines."""
    if progress is None:
        return "bar" if sys.stderr.isatty() else "log"
    return "bar" if progress else "none"


class EpisodeCallback(Protocol):
    """What the episode runner calls after every episode (cf. crocoddyl's callbacks)."""

    def on_episode(self, outcome: Any) -> None: ...


class _Bar:
    """A rich progress bar (mode "bar"), plain stderr lines (mode "log"), or nothing."""

    def __init__(self, label: str, total: int, done: int, mode: str, elapsed: bool = False):
        self.label, self.total, self.done, self.mode = label, total, done, mode
        self.elapsed = elapsed
        self._progress = None

    def __enter__(self):
        if self.mode == "bar":
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            columns = [TextColumn(self.label), MofNCompleteColumn(), BarColumn()]
            if self.elapsed:
                columns.append(TimeElapsedColumn())
            columns.append(TextColumn("{task.fields[status]}"))
            self._progress = Progress(*columns, transient=False)
            self._progress.__enter__()
            self._task = self._progress.add_task(
                self.label, total=self.total, completed=self.done, status=self.status()
            )
        return self

    def status(self) -> str:
        return ""

    def note(self, text: str) -> None:
        """A line above the bar (or on stderr without one)."""
        if self._progress is not None:
            self._progress.console.print(text, markup=False, highlight=False)
        elif self.mode == "log":
            print(text, file=sys.stderr, flush=True)

    def _advance(self, line: str) -> None:
        self.done += 1
        if self._progress is not None:
            self._progress.update(self._task, advance=1, status=self.status())
        elif self.mode == "log":
            print(line, file=sys.stderr, flush=True)

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)


class EpisodeProgress(_Bar):
    """The learning loop's progress: each episode's reward and the mean of the last 10.

    ``recent`` are the rewards of the episodes done before (the mean runs over them too).
    """

    def __init__(self, total: int, done: int, mode: str, recent: Iterable[float | None] = ()):
        super().__init__("episode", total, done, mode)
        self.recent = [r for r in recent if r is not None][-RECENT:]
        self._text = ""

    def status(self) -> str:
        return self._text

    def on_episode(self, outcome: Any) -> None:
        """Advance by one episode (an object with index, total_reward, seconds, reason)."""
        if outcome.total_reward is not None:
            self.recent = (self.recent + [outcome.total_reward])[-RECENT:]
        average = RewardSummary.of(self.recent).mean
        reward = "failed" if outcome.total_reward is None else f"{outcome.total_reward:.4g}"
        self._text = f"reward {reward}  avg10 {average:.4g}"
        line = f"episode {outcome.index + 1}/{self.total}  {self._text}  ({outcome.seconds:.2f} s)"
        if outcome.reason:
            line += f"  failed: {outcome.reason}"
        self._advance(line)


class TrialProgress(_Bar):
    """An experiment's progress over trials, with the best and mean trial score so far.

    ``score`` maps a trial result (a mapping with ``condition``, ``trial``, ``seconds``)
    to one number; ``results`` are the trials already complete.
    """

    def __init__(
        self,
        total: int,
        done: int,
        mode: str,
        score: Callable[[Mapping[str, Any]], float],
        results: Iterable[Mapping[str, Any]] = (),
    ):
        super().__init__("trials", total, done, mode, elapsed=True)
        self.score = score
        self.scores = {(r["condition"], r["trial"]): (r["condition"], score(r)) for r in results}

    def status(self) -> str:
        scores = [(c, s) for c, s in self.scores.values() if math.isfinite(s)]
        if not scores:
            return ""
        best = max(scores, key=lambda cs: cs[1])
        mean = float(np.mean([s for _, s in scores]))
        return f"best {best[1]:.4g} ({best[0]})  mean {mean:.4g}"

    def advance(self, result: Mapping[str, Any]) -> None:
        score = self.score(result)
        self.scores[(result["condition"], result["trial"])] = (result["condition"], score)
        self._advance(
            f"trial {self.done + 1}/{self.total}: {result['condition']} #{result['trial']} "
            f"score {score:.4g} ({result['seconds']:.1f} s)  {self.status()}"
        )

    def failed(self, where: tuple[str, int], error: str) -> None:
        last = error.strip().splitlines()[-1] if error.strip() else "?"
        self.note(f"trial {where[0]} #{where[1]} failed: {last}")
