"""Shared episodes: each runs once per test session (a full episode takes 1-3 s)."""

from __future__ import annotations

import pytest

from tddp_pouring import PouringEpisode, simulate_pour

# Actions (h_g, pour_x, pour_z) for the physics checks, at seed 0 (receiver base at x 0.72).
OVER = (0.3, 0.55, 0.35)  # mouth over the receiver's near half, 0.13 m above its rim
BESIDE = (0.3, 0.2, 0.4)  # far beside the receiver (on the source's side)
PUSH = (0.05, 0.82, 0.25)  # low grasp, low, close to the receiver's centre


@pytest.fixture(scope="session")
def episode() -> PouringEpisode:
    return PouringEpisode()


@pytest.fixture(scope="session")
def over(episode):
    return simulate_pour(0, *OVER, episode=episode)


@pytest.fixture(scope="session")
def beside(episode):
    return simulate_pour(0, *BESIDE, episode=episode)


@pytest.fixture(scope="session")
def push(episode):
    return simulate_pour(0, *PUSH, episode=episode)
