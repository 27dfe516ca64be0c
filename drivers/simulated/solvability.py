"""Can a tip be lifted at all? A breadth-first search over the action lattice inside the tip's corridor.

Every action of the task (`drivers/task.py`) climbs one z step, so the positions an episode can reach form
layers in z: layer k holds the lattice positions (i, j) at height k that can be reached from the origin
through positions where the bond held. The search builds each layer from the one below (every action from
every position of it), keeps only the positions where the tip's bond holds, and says the tip is solvable
if layer SUCCESS_Z_INDEX (z = 14 Å) is not empty: then some sequence of actions lifts the molecule. A
layer holds at most a few hundred positions inside a corridor, so the whole search asks the corridor a few
tens of thousands of positions. Positions are in Å as the batched simulator computes them
(`task.to_angstrom`, float32 as the agent sees them, then float), so the search and a run agree exactly.
numpy only.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from drivers.task import ACTION_STEPS, SUCCESS_Z_INDEX, to_angstrom

_LATERAL_STEPS = np.unique(np.asarray(ACTION_STEPS, dtype=np.int64)[:, :2], axis=0)
if not (np.asarray(ACTION_STEPS)[:, 2] == 1).all():  # the layer-by-layer search rests on it
    raise AssertionError("every action of the task must climb one z step")


def reachable_layers(bond_holds: Callable[[np.ndarray], np.ndarray], top: int = SUCCESS_Z_INDEX) -> list[np.ndarray]:
    """The layers 0 to `top` (or up to the first empty one) of lattice positions (m, 3) reachable with the bond intact.

    `bond_holds(positions_angstrom (m, 3)) -> (m,) bool` is a tip's criterion (`SimulatedTip.bond_holds`).
    Layer 0 is the origin, where the bond is made.
    """
    # The layer as a boolean grid of lateral indices -top..top (a lift climbs one z step per lateral step at
    # most, so it never leaves it): the next layer's candidates are the grid shifted by every action.
    half = top + 1
    layer = np.zeros((2 * half + 1, 2 * half + 1), dtype=bool)
    layer[half, half] = True
    layers = [np.zeros((1, 3), dtype=np.int64)]
    for k in range(1, top + 1):
        candidates = np.zeros_like(layer)
        for dx, dy in _LATERAL_STEPS:
            candidates |= np.roll(layer, (int(dx), int(dy)), axis=(0, 1))
        lateral = np.argwhere(candidates) - half
        index = np.concatenate([lateral, np.full((len(lateral), 1), k, dtype=np.int64)], axis=1)
        holds = np.asarray(bond_holds(to_angstrom(index).astype(float)), dtype=bool)
        layers.append(index[holds])
        layer = np.zeros_like(layer)
        layer[tuple((lateral[holds] + half).T)] = True
        if not holds.any():
            break
    return layers


def is_solvable(bond_holds: Callable[[np.ndarray], np.ndarray]) -> bool:
    """Can the action lattice reach z >= 14 Å (SUCCESS_Z_INDEX) from the origin with the bond intact all the way?"""
    layers = reachable_layers(bond_holds)
    return len(layers) == SUCCESS_Z_INDEX + 1 and len(layers[-1]) > 0
