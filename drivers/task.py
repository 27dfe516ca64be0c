"""The lifting task (paper Fig. 1A, 2A and Methods): the lattice of tip positions, the five actions, the
rewards, and how a step of an episode ends.

This is not an instrument, nor a driver: it is the task the agent is set, written once for everyone who
needs it. The agent (`nanofab_cli/agent/lattice.py` builds its tensors from it, `agent/dyna.py` its model's
rewards), the batched simulator (`nanofab_cli/benchmark/environment.py`) and the lift engine take the
actions and rewards from here, and the simulated microscope (`drivers/simulated/`) its success height; it
lives on the drivers' side because drivers import nothing from `nanofab_cli`. numpy only, no torch.

- **The lattice.** A tip position is a lattice index (i, j, k): the position (0.3 i, 0.3 j, 0.1 k) Å from
  the bonding origin, so that "the same position" is exact.
- **The actions.** Each moves z up by 0.1 Å, alone or with a lateral step of ±0.3 Å in x or y.
- **An episode** starts at the origin with the molecule bonded to the tip. Each step ends it by a
  *rupture* (the tip-molecule bond breaks; reward -1) or a *success* (z at or above 14 Å with the bond
  intact: the molecule, 11.5 Å long, is out of the layer; reward +1), or the episode goes on (+0.01).
"""

from __future__ import annotations

from enum import Enum
from types import MappingProxyType
from typing import Mapping, NamedTuple

import numpy as np

LATERAL_STEP_ANGSTROM = 0.3
Z_STEP_ANGSTROM = 0.1
STEP_ANGSTROM = (LATERAL_STEP_ANGSTROM, LATERAL_STEP_ANGSTROM, Z_STEP_ANGSTROM)
"""One lattice step along x, y and z, Å."""

ACTION_NAMES = ("up", "up+x", "up-x", "up+y", "up-y")
ACTION_STEPS = ((0, 0, 1), (1, 0, 1), (-1, 0, 1), (0, 1, 1), (0, -1, 1))
"""The lattice step of each action, in the order of ACTION_NAMES."""
N_ACTIONS = len(ACTION_NAMES)

STEP_REWARD = 0.01
SUCCESS_REWARD = 1.0
RUPTURE_REWARD = -1.0

SUCCESS_HEIGHT_ANGSTROM = 14.0
"""z at or above which an intact bond is a success (the default of a tip's calibration, too)."""
SUCCESS_Z_INDEX = round(SUCCESS_HEIGHT_ANGSTROM / Z_STEP_ANGSTROM)
"""The success height as a lattice z index: every action climbs one, so an episode has at most this many steps."""


class StepOutcome(str, Enum):
    """How a step of an episode ends."""

    CONTINUE = "continue"
    RUPTURE = "rupture"
    SUCCESS = "success"


REWARD: Mapping[StepOutcome, float] = MappingProxyType({
    StepOutcome.CONTINUE: STEP_REWARD,
    StepOutcome.RUPTURE: RUPTURE_REWARD,
    StepOutcome.SUCCESS: SUCCESS_REWARD,
})
"""The reward of a step, by how it ends."""

_STEP_FLOAT32 = np.asarray(STEP_ANGSTROM, dtype=np.float32)


def to_angstrom(index: np.ndarray) -> np.ndarray:
    """Lattice indices (..., 3) as positions in Å, computed in float32 as the agent's network sees them."""
    return np.asarray(index).astype(np.float32) * _STEP_FLOAT32


def to_index(position_angstrom: np.ndarray) -> np.ndarray:
    """Positions (..., 3) in Å as the nearest lattice indices (int64)."""
    return np.rint(np.asarray(position_angstrom, dtype=float) / np.asarray(STEP_ANGSTROM)).astype(np.int64)


class ClassifiedSteps(NamedTuple):
    """A batch of steps, classified: which ended in a rupture, which in a success, and their rewards."""

    rupture: np.ndarray
    success: np.ndarray
    reward: np.ndarray


def classify_steps(bond_holds: np.ndarray, z_index: np.ndarray) -> ClassifiedSteps:
    """Classify steps on the lattice from whether the bond holds at each new position and its z index."""
    holds = np.asarray(bond_holds, dtype=bool)
    rupture = ~holds
    success = holds & (np.asarray(z_index) >= SUCCESS_Z_INDEX)
    reward = np.where(rupture, REWARD[StepOutcome.RUPTURE],
                      np.where(success, REWARD[StepOutcome.SUCCESS], REWARD[StepOutcome.CONTINUE]))
    return ClassifiedSteps(rupture, success, reward)


def step_outcome(bond_holds: bool, z_angstrom: float) -> StepOutcome:
    """How a step to a position anywhere in space ends (the simulated microscope's tip is not held to the lattice)."""
    if not bond_holds:
        return StepOutcome.RUPTURE
    if z_angstrom >= SUCCESS_HEIGHT_ANGSTROM:
        return StepOutcome.SUCCESS
    return StepOutcome.CONTINUE
