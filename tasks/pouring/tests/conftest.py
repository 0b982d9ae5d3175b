"""Shared episodes: each runs once per test session (a full episode takes about 0.5 s)."""

from __future__ import annotations

import pytest

from tddp_pouring import PouringEpisode, run_episode

# Actions (h_g, pour_x_rel, pour_z) for the physics checks, at seed 0.
LOW_OVER = (0.45, -0.1, 0.25)  # high grasp, low and directly over the receiver
BESIDE = (0.3, -0.55, 0.4)  # far beside the receiver (on the source's side)
PUSH = (0.05, 0.1, 0.25)  # low grasp, low, close to the receiver's centre


@pytest.fixture(scope="session")
def episode() -> PouringEpisode:
    return PouringEpisode()


@pytest.fixture(scope="session")
def low_over(episode):
    return run_episode(0, *LOW_OVER, episode=episode)


@pytest.fixture(scope="session")
def beside(episode):
    return run_episode(0, *BESIDE, episode=episode)


@pytest.fixture(scope="session")
def push(episode):
    return run_episode(0, *PUSH, episode=episode)
