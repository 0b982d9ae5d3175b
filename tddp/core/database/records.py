"""What the episode database hands back (episodes, observations, plans) and how vectors
and numbers are checked and encoded on the way in and out."""

from __future__ import annotations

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


def decode(dim: int | None, blob: bytes | None, where: str) -> np.ndarray | None:
    if blob is None:
        return None
    if dim is None or len(blob) != 8 * dim:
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
