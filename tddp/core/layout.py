"""The layout of a process's input vector, in one place.

A process's input is its input stages' states concatenated in the order of ``from``,
followed by the actions of those input stages that have one, in the same order
(docs/architecture.md). `slices` says where each part sits; everything that
builds such vectors — the forward pass, the reference search, the model update of the
learning loop, the simulated environment and the database's process samples — calls
`assemble`, and the input's names and bounds are laid out by `lay_out`. The covariance of a
belief over that input is block-diagonal (`assemble_covariance`), with zero blocks
for the actions: they are chosen, not uncertain.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

Slices = dict[str, slice]


def slices(
    inputs: Sequence[str],
    state_dims: Mapping[str, int],
    action_dims: Mapping[str, int],
) -> tuple[Slices, Slices]:
    """Where each input stage's state and each acting input's action sit in the input.

    Args:
        inputs: the input stages, in the order of the process's ``from``.
        state_dims: each input stage's state dimension D.
        action_dims: each input stage's action dimension A (0 or absent: no action).

    Returns:
        ``(state slices, action slices)``, both ``{stage: slice}`` into the input vector.
    """
    state_slices: Slices = {}
    action_slices: Slices = {}
    offset = 0
    for name in inputs:
        state_slices[name] = slice(offset, offset + state_dims[name])
        offset += state_dims[name]
    for name in inputs:
        if action_dims.get(name, 0):
            action_slices[name] = slice(offset, offset + action_dims[name])
            offset += action_dims[name]
    return state_slices, action_slices


def lay_out(
    state_slices: Slices,
    action_slices: Slices,
    state_parts: Mapping[str, Sequence],
    action_parts: Mapping[str, Sequence],
) -> list:
    """Per-stage parts of the input (its names, its rows of bounds) as one list in the
    input's order: each input stage's state part, then each acting stage's action part."""
    out: list = []
    for name in state_slices:
        out.extend(state_parts[name])
    for name in action_slices:
        out.extend(action_parts[name])
    return out


def _width(state_slices: Slices, action_slices: Slices) -> int:
    return max((s.stop for s in (*state_slices.values(), *action_slices.values())), default=0)


def assemble(
    state_slices: Slices,
    action_slices: Slices,
    states: Mapping[str, np.ndarray],
    actions: Mapping[str, np.ndarray],
    batch: int | None = None,
) -> np.ndarray:
    """The input vectors (B, D_in) from each stage's state and action.

    Args:
        state_slices: where each input stage's state goes (from `slices`).
        action_slices: where each acting stage's action goes.
        states: stage -> state, (B, D) or (D,) (broadcast over the batch).
        actions: stage -> action, (B, A) or (A,).
        batch: B; by default the largest leading size among the given arrays.

    Returns:
        (B, D_in) float array; a ``KeyError`` names a stage whose part is missing.
    """
    parts = [(where, states[name]) for name, where in state_slices.items()]
    parts += [(where, actions[name]) for name, where in action_slices.items()]
    parts = [(where, np.asarray(part, float)) for where, part in parts]
    parts = [(where, part.reshape(-1, where.stop - where.start)) for where, part in parts]
    if batch is None:
        batch = max((len(part) for _, part in parts), default=1)
    out = np.empty((batch, _width(state_slices, action_slices)))
    for where, part in parts:
        out[:, where] = part
    return out


def assemble_covariance(
    state_slices: Slices,
    action_slices: Slices,
    covs: Mapping[str, np.ndarray],
    batch: int,
) -> np.ndarray:
    """The block-diagonal input covariance (B, D_in, D_in): each input stage's covariance
    (B, D, D) or (D, D) on its block, zeros elsewhere (the actions are exact)."""
    width = _width(state_slices, action_slices)
    out = np.zeros((batch, width, width))
    for name, where in state_slices.items():
        out[:, where, where] = covs[name]
    return out
