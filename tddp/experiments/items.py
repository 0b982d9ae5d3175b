"""The work of an experiment as items for the executor's workers: pydantic models.

A trial item holds everything its worker needs (the resolved task as plain data, seeds,
folders, plugin modules), so that a trial's results depend on its seed alone. A trial's
``key`` hashes its definition (not its folder or the executor) and is stored in its
result.json: a result written by another definition is never taken for this one.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pydantic

from tddp.experiments.conditions import Experiment
from tddp.experiments.schema import folder_name


class Item(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)


class ModelSetItem(Item):
    """Learn a random-action model database: ``episodes`` episodes into ``database``.

    ``trial`` is the trial whose own database it is (``None``: shared by every trial).
    """

    plugins: list[str]
    task: dict[str, Any]
    database: str
    episodes: int
    seed: int
    random_planner: dict[str, Any]
    name: str = ""
    trial: int | None = None


class ModelSet(Item):
    """One model set of an off-line trial; ``shared`` databases serve every trial."""

    name: str
    episodes: int
    seed: int
    shared: bool
    database: str


class OfflinePlan(Item):
    """An off-line trial: test episodes planned with each model set's models."""

    test_episodes: int
    random_planner: dict[str, Any]
    model_sets: list[ModelSet]
    train_references: bool = False
    reference_passes: int = 1
    reference_tolerance: float = 0.0

    def public(self) -> dict[str, Any]:
        """What the trial's definition is, without where the databases are (the training
        settings only when the references are trained: without, results are as before)."""
        out = {
            "test_episodes": self.test_episodes,
            "random_planner": self.random_planner,
            "model_sets": [m.model_dump(exclude={"database"}) for m in self.model_sets],
        }
        if self.train_references:
            out["reference_training"] = {
                "rounds": self.reference_passes,
                "tolerance": self.reference_tolerance,
            }
        return out


class TrialItem(Item):
    """One trial (condition, trial index) for a worker."""

    experiment: str
    condition: str
    folder: str
    trial: int
    seed: int
    kind: Literal["online", "offline"]
    task: dict[str, Any]
    task_file: str
    online: dict[str, Any] | None
    offline: OfflinePlan | None
    key: str
    directory: str
    plugins: list[str]
    git: str | None


def trial_seed(root: int, trial: int) -> int:
    """The seed of trial ``trial``: the same for every condition."""
    sequence = np.random.SeedSequence(root, spawn_key=(0, trial))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def model_seed(root: int, trial: int | None = None) -> int:
    """Seed of the random-action episodes; one for all model sets (the smaller set's
    episodes are then the first episodes of the larger)."""
    key = (1,) if trial is None else (1, trial)
    sequence = np.random.SeedSequence(root, spawn_key=key)
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def _key(data: dict[str, Any]) -> str:
    canonical = json.dumps(data, sort_keys=True, default=repr)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def plan_items(
    experiment: Experiment, directory: Path, plugins: list[str], git: str | None
) -> tuple[list[ModelSetItem], list[TrialItem]]:
    """(model-set items, trial items) of the whole experiment."""
    spec = experiment.spec
    models: dict[str, ModelSetItem] = {}
    trials = []
    for condition in experiment.conditions:
        for trial in range(spec.trials):
            seed = trial_seed(spec.seed, trial)
            trial_dir = directory / "trials" / condition.folder / str(trial)
            offline = None
            if spec.kind == "offline":
                sets = []
                for name, episodes in spec.offline.model_sets.items():
                    shared = spec.offline.shared_models
                    # Conditions that observe the same world (model_key) share a set's
                    # database: the experiment's own, or (not shared) the trial's own.
                    stem = f"{folder_name(name)}-{condition.model_key}"
                    folder = directory / "models"
                    if not shared:
                        folder = folder / f"trial-{trial}"
                    database = folder / f"{stem}.sqlite"
                    seed_of_set = model_seed(spec.seed, None if shared else trial)
                    models.setdefault(
                        str(database),
                        ModelSetItem(
                            plugins=plugins,
                            task=condition.task,
                            database=str(database),
                            episodes=episodes,
                            seed=seed_of_set,
                            random_planner=spec.offline.random_planner,
                            name=name,
                            trial=None if shared else trial,
                        ),
                    )
                    sets.append(
                        ModelSet(
                            name=name,
                            episodes=episodes,
                            seed=seed_of_set,
                            shared=shared,
                            database=str(database),
                        )
                    )
                offline = OfflinePlan(
                    test_episodes=spec.offline.test_episodes,
                    random_planner=spec.offline.random_planner,
                    model_sets=sets,
                    train_references=spec.offline.train_references,
                    reference_passes=spec.offline.reference_passes,
                    reference_tolerance=spec.offline.reference_tolerance,
                )
            fields = {
                "experiment": spec.name,
                "condition": condition.name,
                "folder": condition.folder,
                "trial": trial,
                "seed": seed,
                "kind": spec.kind,
                "task": condition.task,
                "task_file": condition.task_file,
                "online": spec.online.model_dump() if spec.kind == "online" else None,
            }
            key = _key({**fields, "offline": None if offline is None else offline.public()})
            trials.append(
                TrialItem(
                    **fields,
                    offline=offline,
                    key=key,
                    directory=str(trial_dir),
                    plugins=plugins,
                    git=git,
                )
            )
    return list(models.values()), trials
