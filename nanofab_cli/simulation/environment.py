"""The synthetic lifting task (paper Fig. 2A) for a batch of runs, on the lattice of tip positions."""

from __future__ import annotations

from typing import NamedTuple

import torch

from drivers.simulated.corridor import Corridor
from drivers.task import RUPTURE_REWARD, STEP_REWARD, SUCCESS_REWARD, SUCCESS_Z_INDEX
from nanofab_cli.agent import lattice


class Step(NamedTuple):
    position: torch.Tensor
    reward: torch.Tensor
    rupture: torch.Tensor
    success: torch.Tensor


class LiftingTask:
    """Bond rupture by the corridor criterion; success at z >= 14 Å with the bond intact."""

    def __init__(self, corridor: Corridor):
        self.corridor = corridor

    def step(self, position: torch.Tensor, action: torch.Tensor) -> Step:
        """Move every run's tip (lattice indices (runs, 3)) by its action and classify the new position."""
        new = position + lattice.ACTION_STEPS[action]
        holds = torch.from_numpy(self.corridor.bond_holds(lattice.to_angstrom(new).double().numpy()))
        rupture = ~holds
        success = holds & (new[:, 2] >= SUCCESS_Z_INDEX)
        reward = torch.full((len(new),), STEP_REWARD)
        reward[success] = SUCCESS_REWARD
        reward[rupture] = RUPTURE_REWARD
        return Step(new, reward, rupture, success)
