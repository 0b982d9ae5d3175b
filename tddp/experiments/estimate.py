"""How long an experiment will take: its episodes, times one episode measured here.

``tddp experiment --check`` runs one episode of the first condition's task (into a
database that is thrown away) and multiplies. It is a rough figure: the first episode
plans without learned models, later ones query models that grow with every episode, and
a shared machine's other load slows every episode alike. On two shared cores fig8-quick
(300 episodes) took 12 min 28 s, about 5 s per episode and worker.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tddp.core.learning import learn
from tddp.core.task import load_task
from tddp.experiments.conditions import Experiment


@dataclass(frozen=True)
class Estimate:
    """Episodes of an experiment, how they split over workers, and the measured time."""

    trials: int  # conditions × trials: the units that run in parallel
    episodes_per_trial: int
    random_episodes: int  # off-line: the model sets' random-action episodes
    workers: int
    episode_seconds: float

    @property
    def episodes(self) -> int:
        """Every episode the experiment runs."""
        return self.trials * self.episodes_per_trial + self.random_episodes

    @property
    def seconds(self) -> float:
        """Wall seconds: rounds of ``workers`` trials, each its episodes long."""
        rounds = math.ceil(self.trials / max(1, self.workers))
        random_rounds = math.ceil(self.random_episodes / max(1, self.workers))
        return (rounds * self.episodes_per_trial + random_rounds) * self.episode_seconds

    def line(self) -> str:
        """One line for ``--check``."""
        return (
            f"estimate: {self.episodes} episodes ({self.trials} trials × "
            f"{self.episodes_per_trial}"
            + (f", and {self.random_episodes} random-action ones" if self.random_episodes else "")
            + f") on {self.workers} worker(s), at {self.episode_seconds:.2g} s per episode "
            f"(one episode, measured now): about {_duration(self.seconds)}; later episodes "
            "plan with learned models, which may take longer"
        )


def count(experiment: Experiment, workers: int) -> tuple[int, int, int]:
    """(trials, episodes per trial, random-action episodes) of ``experiment``."""
    spec = experiment.spec
    trials = len(experiment.conditions) * spec.trials
    if spec.kind == "online":
        return trials, spec.online.episodes, 0
    offline = spec.offline
    per_trial = len(offline.model_sets) * offline.test_episodes
    random = sum(offline.model_sets.values())
    if offline.shared_models:
        random *= len({c.model_key for c in experiment.conditions})
    else:
        random *= trials
    return trials, per_trial, random


def measure_episode(experiment: Experiment) -> float:
    """Seconds of one episode of the first condition's task, run here and thrown away."""
    condition = experiment.conditions[0]
    task = load_task(condition.task)
    with tempfile.TemporaryDirectory(prefix="tddp-estimate-") as folder:
        start = time.perf_counter()
        learn(task, 1, Path(folder) / "estimate.sqlite", experiment.spec.seed, progress=False)
        return time.perf_counter() - start


def estimate(experiment: Experiment, workers: int) -> Estimate:
    """The `Estimate` of ``experiment`` on ``workers`` workers, one episode measured."""
    trials, per_trial, random = count(experiment, workers)
    return Estimate(trials, per_trial, random, workers, measure_episode(experiment))


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
