"""What the episode database hands back (episodes, observations, plans) and how vectors
and numbers are checked and encoded on the way in and out."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tddp.core.errors import DatabaseError

VECTOR_DTYPE = np.dtype("<f8")
_INT64 = (-(2**63), 2**63 - 1)


@dataclass(frozen=True)
class EpisodeRow:
    """One episode; ``started`` and ``ended`` are UNIX times (s), ``ended`` None while running."""

    id: int
    index: int
    task_name: str | None
    task_hash: str | None
    seed: int
    status: str
    reason: str | None
    total_reward: float | None
    started: float
    ended: float | None


@dataclass(frozen=True)
class Observation:
    """What was observed at one stage: ``state`` (D,), ``action`` (A,) or None, ``reward``."""

    stage: str
    state: np.ndarray
    action: np.ndarray | None
    reward: float | None


@dataclass(frozen=True)
class PlanRow:
    """One planner call: predicted J (``value``), wall-clock ``seconds``, ``iterations``."""

    stage: str
    planner: str
    value: float
    seconds: float
    iterations: int


@dataclass
class Buffer:
    """What an episode recorded so far; written by ``finish_episode``."""

    # stage -> (state_dim, state bytes, action_dim, action bytes, reward)
    observations: dict[str, tuple] = field(default_factory=dict)
    # (stage, planner, value, seconds, iterations)
    plans: list[tuple] = field(default_factory=list)
    # name -> npz bytes of a component's state after the episode (e.g. a planner's)
    states: dict[str, bytes] = field(default_factory=dict)
    # stage -> (kind, JSON list of the successor stages taken)
    branches: dict[str, tuple[str, str]] = field(default_factory=dict)


def encode(name: str, value: Any) -> tuple[int, bytes]:
    """A 1-D vector as (dimension, little-endian float64 bytes)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a vector of real numbers, got {value!r}") from error
    if array.ndim != 1:
        raise ValueError(f"{name} must be a 1-D vector, got an array of shape {array.shape}")
    return array.shape[0], array.astype(VECTOR_DTYPE, copy=False).tobytes()


def damaged(where: str, what: str) -> DatabaseError:
    """The one error every reader raises for contents no tddp writes."""
    return DatabaseError(
        f"{where}: {what}; the database is damaged (export what is readable with "
        "`tddp export`, or pass another path)"
    )


def _number(value: Any, where: str, name: str, optional: bool = True) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise damaged(where, f"{name} is {value!r} ({type(value).__name__}), not a number")
    return float(value)


def _whole(value: Any, where: str, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise damaged(where, f"{name} is {value!r} ({type(value).__name__}), not an integer")
    return value


def _text(value: Any, where: str, name: str) -> str | None:
    if value is not None and not isinstance(value, str):
        raise damaged(where, f"{name} is {value!r} ({type(value).__name__}), not text")
    return value


def episode_row(row: tuple, path) -> EpisodeRow:
    """An `EpisodeRow` from the columns of ``episodes``, every column's type checked."""
    id_, index, task_name, task_hash, seed, status, reason, total, started, ended = row
    where = f"{path}, episode id {id_!r}"
    _whole(id_, where, "its id")
    if status not in ("running", "done", "failed"):
        raise damaged(where, f"its status is {status!r}")
    return EpisodeRow(
        id_,
        _whole(index, where, "its index"),
        _text(task_name, where, "its task name"),
        _text(task_hash, where, "its task hash"),
        _whole(seed, where, "its seed"),
        status,
        _text(reason, where, "its reason"),
        _number(total, where, "its total_reward"),
        _number(started, where, "its start time", optional=False),
        _number(ended, where, "its end time"),
    )


def plan_row(row: tuple, where: str) -> PlanRow:
    stage, planner, value, seconds, iterations = row
    value = _number(value, where, "a plan's value")
    return PlanRow(
        _text(stage, where, "a plan's stage") or "",
        _text(planner, where, "a plan's planner") or "",
        math.nan if value is None else value,
        _number(seconds, where, "a plan's seconds", optional=False),
        _whole(iterations, where, "a plan's iterations"),
    )


def reward_of(value: Any, where: str) -> float | None:
    return _number(value, where, "the reward")


def decode(dim: int | None, blob: bytes | None, where: str) -> np.ndarray | None:
    if blob is None:
        return None
    if not isinstance(blob, bytes):
        raise damaged(where, f"a stored vector is {type(blob).__name__}, not a blob")
    if isinstance(dim, bool) or not isinstance(dim, int) or dim < 0 or len(blob) != 8 * dim:
        raise DatabaseError(
            f"{where}: the stored vector has {len(blob)} bytes but dimension {dim}; "
            "the database is damaged"
        )
    return np.frombuffer(blob, dtype=VECTOR_DTYPE).astype(np.float64)


def real(value: Any, name: str) -> float | None:
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a real number or None, got {value!r}") from error


def integer(value: Any, name: str) -> int:
    try:
        number = int(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be an integer, got {value!r}") from error
    if number != value or not _INT64[0] <= number <= _INT64[1]:
        raise ValueError(f"{name} must be an integer in the signed 64-bit range, got {value!r}")
    return number


def json_number(value: float | None) -> float | None:
    # Strict JSON has no NaN or infinity; they are exported as null.
    return value if value is not None and math.isfinite(value) else None


def json_vector(vector: np.ndarray | None) -> list | None:
    if vector is None:
        return None
    return [json_number(float(x)) for x in vector]


def taken_branches(where: str, taken) -> list[str]:
    """The stored JSON list of branches taken, or a damaged-database error at ``where``."""
    try:
        value = json.loads(taken)
    except (TypeError, ValueError, RecursionError):
        value = None
    if not isinstance(value, list) or not all(isinstance(b, str) for b in value):
        raise damaged(
            where, f"the branches taken are {str(taken)[:80]!r}, not a JSON list of names"
        )
    return value
