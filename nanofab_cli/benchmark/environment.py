"""The synthetic lifting task (paper Fig. 2A) as a batched environment: many runs, each with its tip, on the lattice.

`LiftingEnvironment` owns where each run's tip is and whether the run is in an episode; nothing else.
`reset` starts an episode for chosen runs (every run by default) at the bonding origin; `step` moves
every run in an episode by its action, and the task (`drivers/task.py`) decides how the step ends, by
the corridor of the run's tip (`drivers/simulated/tip.py`; a tip may change between episodes and drift
during one, `drivers/simulated/nonstationary.py`, which the environment does not see): a rupture or a success ends the run's
episode and leaves its tip where the episode ended; `select` keeps some runs and drops the others.

It knows no agent and keeps no records: the runner (`benchmark/runner.py`) drives it and does its own
bookkeeping. A Gymnasium environment would wrap it with runs = 1 (positions and rewards as numpy).
Positions are lattice indices, (runs, 3) int64 tensors; rows are runs, in the order of the tips.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from drivers import task
from drivers.simulated.tip import TipBatch
from nanofab_cli.agent import lattice


class Step(NamedTuple):
    """One step of every run, (runs, ...) each; a run that was not in an episode did not move."""

    position: torch.Tensor
    """Where each run's tip is after the step (lattice indices)."""
    reward: torch.Tensor
    """The task's reward of the step (float32); 0 for a run that did not move."""
    rupture: torch.Tensor
    """The run's episode ended in a rupture at this step."""
    success: torch.Tensor
    """The run's episode ended in a success at this step."""
    terminal: torch.Tensor
    """The run's episode ended at this step (rupture or success)."""
    moved: torch.Tensor
    """The run was in an episode and took this step."""


class LiftingEnvironment:
    """The lifting task for a batch of runs: reset chosen runs, step those in an episode, select runs to keep."""

    def __init__(self, tips: TipBatch):
        self.tips = tips
        self.position = torch.zeros(len(tips), 3, dtype=torch.long)
        self.in_episode = torch.zeros(len(tips), dtype=torch.bool)
        """Which runs are in an episode: reset puts them in, a rupture or a success takes them out."""

    @property
    def runs(self) -> int:
        return len(self.tips)

    def reset(self, rows: torch.Tensor | None = None) -> torch.Tensor:
        """Start an episode for the runs `rows` (default: every run), their tips at the origin; every run's position.

        The tips are told (`TipBatch.start_episode`): a changing tip may change now, a drifting one drifts anew."""
        self.tips.start_episode(None if rows is None else rows.numpy())
        if rows is None:
            self.position = torch.zeros(self.runs, 3, dtype=torch.long)
            self.in_episode = torch.ones(self.runs, dtype=torch.bool)
        else:
            self.position = self.position.index_fill(0, rows, 0)
            self.in_episode = self.in_episode.index_fill(0, rows, True)
        return self.position

    def step(self, action: torch.Tensor) -> Step:
        """Move every run in an episode by its action (an index into the task's actions, (runs,)); the others stay.

        Only the runs that move are asked whether their bond holds, so that the answer of one run cannot
        depend on what the others do.
        """
        moved = self.in_episode
        rows = moved.nonzero().squeeze(1)
        target = self.position[rows] + lattice.ACTION_STEPS[action[rows]]
        holds = self.tips.bond_holds(lattice.to_angstrom(target).double().numpy(), rows.numpy())
        steps = task.classify_steps(holds, target[:, 2].numpy())
        rupture = torch.zeros(self.runs, dtype=torch.bool).index_put_((rows,), torch.from_numpy(steps.rupture))
        success = torch.zeros(self.runs, dtype=torch.bool).index_put_((rows,), torch.from_numpy(steps.success))
        reward = torch.zeros(self.runs).index_put_((rows,), torch.from_numpy(steps.reward).to(torch.float32))
        terminal = rupture | success
        self.position = self.position.index_copy(0, rows, target)
        self.in_episode = moved & ~terminal
        return Step(self.position, reward, rupture, success, terminal, moved)

    def select(self, rows: torch.Tensor) -> None:
        """Keep the runs `rows` only, in that order (their tips, positions and episodes with them)."""
        self.tips = self.tips.select(rows.numpy())
        self.position = self.position[rows]
        self.in_episode = self.in_episode[rows]
