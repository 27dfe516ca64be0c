"""The environment model (paper Methods, "Exploiting the Cartesian state description"): Dyna samples.

A sample starts at a random unique visited state, walks 0 to 4 random steps (one of the five lateral
choices with z either +0.1 or -0.1 Å) without ever stepping onto a known rupture position, then takes
a random action. The successor's reward is -1 (terminal) at a known rupture position, +1 (terminal)
at a known success position and +0.01 otherwise; with AgentConfig.corridor_labels (not the paper's) also -1
where the corridor planner's belief says the bond more likely breaks (`believed_breaks`).

The model depends only on the experience, which is fixed while the network trains, so the samples of
many training steps are drawn in one vectorised call. Positions are walked as run-tagged lattice keys:
a step adds a constant to a key, and membership is asked of a `KeySet` of all runs' keys, only for the
samples still walking.
"""

from __future__ import annotations

from typing import Callable

import torch

from drivers.task import RUPTURE_REWARD, STEP_REWARD, SUCCESS_REWARD  # the task's rewards, also as dyna.*
from nanofab_cli.agent import lattice
from nanofab_cli.agent.replay import PACKED_TO_ANGSTROM, KnownPositions, pack


def model_samples(
    known: KnownPositions, n: int, max_walk: int, generator: torch.Generator,
    breaks: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """n model transitions per run as lattice indices: (s, a, r, s', terminal), each (runs, n, ...).

    `breaks(successors' lattice indices (runs, n, 3), their run-tagged keys)`, if given, says where else a successor
    is a rupture (a belief's, `believed_breaks`); None: only at a known rupture position, as the paper's model."""
    runs = known.visited_count.shape[0]
    pick = (torch.rand(runs, n, generator=generator) * known.visited_count.unsqueeze(1)).long()
    pick = torch.minimum(pick, (known.visited_count - 1).clamp(min=0).unsqueeze(1))
    row = torch.arange(runs).unsqueeze(1)
    position = lattice.with_row(known.visited[known.visited_offset.unsqueeze(1) + pick], row)
    walk_length = torch.randint(0, max_walk + 1, (runs, n), generator=generator)
    moves = torch.randint(0, len(lattice.MODEL_WALK_STEPS), (max_walk, runs, n), generator=generator)
    for step in range(max_walk):
        walking = (walk_length > step).nonzero(as_tuple=True)
        here = position[walking]
        proposal = here + lattice.MODEL_WALK_KEY_STEPS[moves[step][walking]]
        position[walking] = torch.where(known.ruptures.contains(proposal), here, proposal)
    action = torch.randint(0, lattice.N_ACTIONS, (runs, n), generator=generator)
    successor = position + lattice.ACTION_KEY_STEPS[action]
    rupture = known.ruptures.contains(successor)
    if breaks is not None:
        rupture = rupture | breaks(lattice.split_key(successor)[1], successor)
    success = known.successes.contains(successor) & ~rupture
    reward = torch.full((runs, n), STEP_REWARD)
    reward[success] = SUCCESS_REWARD
    reward[rupture] = RUPTURE_REWARD
    _, s = lattice.split_key(position)
    return s, action, reward, s + lattice.ACTION_STEPS[action], rupture | success


def model_batches(known: KnownPositions, steps: int, per_step: int, max_walk: int, generator: torch.Generator,
                  breaks: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None) -> torch.Tensor:
    """Model samples for `steps` training steps, packed in Å: (steps, runs, per_step, 9)."""
    runs = known.visited_count.shape[0]
    packed = pack(*model_samples(known, steps * per_step, max_walk, generator, breaks)).mul_(PACKED_TO_ANGSTROM)
    return packed.view(runs, steps, per_step, -1).transpose(0, 1)
