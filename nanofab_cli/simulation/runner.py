"""Run many independent agents against the synthetic task, all as one batched computation."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from drivers.simulated.corridor import Corridor
from nanofab_cli.agent import AgentConfig, kinds, lattice
from nanofab_cli.agent.interface import LiftingAgent
from nanofab_cli.simulation.environment import LiftingTask

# Value-function snapshots of the showcase run (for the report's Fig. 2C) after these episodes.
SNAPSHOT_EPISODES = (1, 2, 5, 10, 20, 40)


@dataclass
class RunRecord:
    """What one run did: n (the episode of first success, or None) and the evidence behind it."""

    run: int
    n: int | None = None
    episode_lengths: list[int] = field(default_factory=list)
    ruptures: list[list[float]] = field(default_factory=list)
    rupture_episodes: list[int] = field(default_factory=list)
    success_trajectory: list[list[float]] | None = None


@dataclass
class Showcase:
    """Every trajectory of one run and its network after chosen episodes (bounded: one run per variant)."""

    run: int = 0
    trajectories: list[list[list[float]]] = field(default_factory=list)
    snapshots: list[dict] = field(default_factory=list)


@dataclass
class VariantResult:
    variant: str
    runs: list[RunRecord]
    showcase: Showcase
    wall_time_s: float


@dataclass
class Progress:
    variant: str
    episode: int
    finished: int
    successes: int
    runs: int


def _angstrom(index: torch.Tensor) -> list:
    return np.round(lattice.to_angstrom(index).double().numpy(), 4).tolist()


def simulate_variant(
    variant: str,
    runs: int,
    corridor: Corridor,
    max_episodes: int = 150,
    seed: int = 0,
    base_config: AgentConfig | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    on_success: Callable[[int, LiftingAgent], None] | None = None,
) -> VariantResult:
    """Advance `runs` agents of one variant together until each succeeds or reaches max_episodes.

    It computes on torch's current threads; `simulate` runs it on one (see `job.RUN_SHARDS`), so that
    the results do not depend on how threaded kernels split their sums.
    """
    started = time.perf_counter()
    agent = kinds.of_variant(variant).create(variant, runs, seed=seed, base=base_config)
    task = LiftingTask(corridor)
    records = [RunRecord(run=i) for i in range(runs)]
    showcase = Showcase(run=0)
    run_ids = torch.arange(runs)  # the run behind each row of the agent's batch
    finished = 0
    for episode in range(1, max_episodes + 1):
        if len(run_ids) == 0:
            break
        rows = len(run_ids)
        position = torch.zeros(rows, 3, dtype=torch.long)
        in_episode = torch.ones(rows, dtype=torch.bool)
        path = [position]
        success = torch.zeros(rows, dtype=torch.bool)
        while bool(in_episode.any()):
            action = agent.act(position)
            step = task.step(position, action)
            terminal = step.rupture | step.success
            agent.observe(position, action, step.reward, step.position, terminal, in_episode)
            for row in (in_episode & step.rupture).nonzero().squeeze(1).tolist():
                record = records[int(run_ids[row])]
                record.ruptures.append(_angstrom(step.position[row]))
                record.rupture_episodes.append(episode)
            success |= in_episode & step.success
            position = torch.where(in_episode.unsqueeze(1), step.position, position)
            path.append(position)
            in_episode &= ~terminal
        agent.end_episode()
        trajectory = torch.stack(path, dim=1)  # (rows, steps + 1, 3); finished rows repeat their end
        lengths = (trajectory[:, 1:] != trajectory[:, :-1]).any(dim=2).sum(dim=1)
        for row, run in enumerate(run_ids.tolist()):
            record = records[run]
            record.episode_lengths.append(int(lengths[row]))
            if bool(success[row]):
                record.n = episode
                record.success_trajectory = _angstrom(trajectory[row, : int(lengths[row]) + 1])
            if run == showcase.run:
                showcase.trajectories.append(_angstrom(trajectory[row, : int(lengths[row]) + 1]))
        if on_success is not None:
            for row in success.nonzero().squeeze(1).tolist():
                on_success(int(run_ids[row]), agent.subset(torch.tensor([row])))
        keep = ~success
        finished += int(success.sum())
        if episode == max_episodes:
            finished = runs
        if on_progress:
            successes = sum(r.n is not None for r in records)
            on_progress(Progress(variant, episode, finished, successes, runs))
        if episode == max_episodes:
            break
        if not bool(keep.all()):
            agent.select(keep.nonzero().squeeze(1))
            run_ids = run_ids[keep]
        if len(run_ids) == 0:
            break
        agent.train()
        if showcase.run in run_ids.tolist() and episode in SNAPSHOT_EPISODES:
            row = run_ids.tolist().index(showcase.run)
            showcase.snapshots.append({"episode": episode, "params": agent.snapshot(row)})
    return VariantResult(variant, records, showcase, time.perf_counter() - started)
