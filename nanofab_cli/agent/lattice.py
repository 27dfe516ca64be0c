"""Tip positions as integer lattice indices, so that "the same position" is exact: the task's lattice as torch tensors.

The lattice and the five actions are the task's (`drivers/task.py`, paper Fig. 1A): a lattice index
(i, j, k) is the position (0.3 i, 0.3 j, 0.1 k) Å, and every action moves z by +0.1 Å, with no lateral
move or one of ±0.3 Å in x or y. Here they become the tensors the agent computes with, and run-tagged keys.
"""

from __future__ import annotations

import torch

from drivers import task

# The task's constants, under the names the agent's modules use (`lattice.N_ACTIONS`, ...).
from drivers.task import ACTION_NAMES, LATERAL_STEP_ANGSTROM, N_ACTIONS, STEP_ANGSTROM, Z_STEP_ANGSTROM

ACTION_STEPS = torch.tensor(task.ACTION_STEPS, dtype=torch.long)

# The environment model's random walk: the five lateral choices with z either up or down.
_LATERAL = torch.tensor([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=torch.long)
MODEL_WALK_STEPS = torch.cat(
    [torch.cat([_LATERAL, torch.full((5, 1), dz)], dim=1) for dz in (1, -1)], dim=0
)

_STEP = torch.tensor(STEP_ANGSTROM, dtype=torch.float32)
_OFFSET = 1 << 15
_BITS = 16


def to_angstrom(index: torch.Tensor) -> torch.Tensor:
    """Lattice indices (..., 3) to positions in Å (float32)."""
    return index.to(torch.float32) * _STEP


def key(index: torch.Tensor, row: torch.Tensor | None = None) -> torch.Tensor:
    """One int64 per position (..., 3), unique within +-32767 lattice steps; `row` tags the run it belongs to."""
    shifted = index.to(torch.int64) + _OFFSET
    k = (shifted[..., 0] << (2 * _BITS)) | (shifted[..., 1] << _BITS) | shifted[..., 2]
    if row is not None:
        k = k | (row.to(torch.int64) << (3 * _BITS))
    return k


def split_key(k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The inverse of `key`: (row, lattice index (..., 3))."""
    mask = (1 << _BITS) - 1
    index = torch.stack([(k >> (2 * _BITS)) & mask, (k >> _BITS) & mask, k & mask], dim=-1) - _OFFSET
    return k >> (3 * _BITS), index


def with_row(k: torch.Tensor, row: torch.Tensor) -> torch.Tensor:
    """Untagged keys tagged with the run they belong to (as `key(index, row)` would tag them)."""
    return k | (row.to(torch.int64) << (3 * _BITS))


def strip_row(k: torch.Tensor) -> torch.Tensor:
    """A key without its run tag."""
    return k & ((1 << (3 * _BITS)) - 1)


def key_step(step: torch.Tensor) -> torch.Tensor:
    """What a lattice step (..., 3) adds to a key: key(i + step) == key(i) + key_step(step) within range."""
    step = step.to(torch.int64)
    return (step[..., 0] << (2 * _BITS)) + (step[..., 1] << _BITS) + step[..., 2]


ACTION_KEY_STEPS = key_step(ACTION_STEPS)
MODEL_WALK_KEY_STEPS = key_step(MODEL_WALK_STEPS)
