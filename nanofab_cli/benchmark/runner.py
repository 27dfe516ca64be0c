"""Run many independent agents against the synthetic task, all as one batched computation.

The runner drives the batched lifting environment (`benchmark/environment.py`) with one agent per run,
episode after episode: the episode loop (act, step, observe) is `run_episode`; around it the runner keeps
its bookkeeping (each run's record, the showcase run, progress) and trains the agents between episodes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np
import torch

from drivers.simulated.tip import TipBatch
from nanofab_cli.agent import kinds, lattice
from nanofab_cli.agent.interface import LiftingAgent
from nanofab_cli.benchmark.environment import LiftingEnvironment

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
    tip_changes: list[dict] | None = None
    """Each change of the run's apex (`nonstationary.RunHistory.changes`); None when the tips do not change."""


@dataclass
class ShowcaseRun:
    """The showcase run of a shard: every trajectory of one run and its agent's snapshots after chosen episodes
    (bounded: one run per variant). The report reads it as `report.groups.ShowcaseSnapshots`."""

    run: int = 0
    trajectories: list[list[list[float]]] = field(default_factory=list)
    snapshots: list[dict] = field(default_factory=list)


@dataclass
class VariantResult:
    variant: str
    runs: list[RunRecord]
    showcase: ShowcaseRun
    wall_time_s: float


@dataclass
class Progress:
    variant: str
    episode: int
    finished: int
    successes: int
    runs: int


class Episode(NamedTuple):
    """One episode of every run in the batch, (rows, ...) each."""

    trajectory: torch.Tensor
    """Lattice positions (rows, steps + 1, 3), from the origin; a run that finished early repeats its end."""
    lengths: torch.Tensor
    """Steps each run took; its last position, trajectory[row, lengths[row]], is where its episode ended."""
    rupture: torch.Tensor
    success: torch.Tensor


def _angstrom(index: torch.Tensor) -> list:
    return np.round(lattice.to_angstrom(index).double().numpy(), 4).tolist()


def run_episode(environment: LiftingEnvironment, agent: LiftingAgent) -> Episode:
    """One episode of every run: the agents act, the environment steps, the agents observe, until all have ended."""
    position = environment.reset()
    path = [position]
    rupture = torch.zeros(environment.runs, dtype=torch.bool)
    success = torch.zeros(environment.runs, dtype=torch.bool)
    while bool(environment.in_episode.any()):
        action = agent.act(position)
        step = environment.step(action)
        agent.observe(position, action, step.reward, step.position, step.terminal, step.moved)
        rupture |= step.rupture
        success |= step.success
        position = step.position
        path.append(position)
    trajectory = torch.stack(path, dim=1)
    lengths = (trajectory[:, 1:] != trajectory[:, :-1]).any(dim=2).sum(dim=1)
    return Episode(trajectory, lengths, rupture, success)


def _record(episode_number: int, episode: Episode, run_ids: list[int], records: list[RunRecord],
            showcase: ShowcaseRun) -> None:
    """Each run's record of the episode: its length, where it ruptured or its successful path; the showcase's path."""
    for row, run in enumerate(run_ids):
        record = records[run]
        length = int(episode.lengths[row])
        path = episode.trajectory[row, : length + 1]
        if bool(episode.rupture[row]):
            record.ruptures.append(_angstrom(path[-1]))
            record.rupture_episodes.append(episode_number)
        record.episode_lengths.append(length)
        if bool(episode.success[row]):
            record.n = episode_number
            record.success_trajectory = _angstrom(path)
        if run == showcase.run:
            showcase.trajectories.append(_angstrom(path))


def simulate_variant(
    variant: str,
    tips: TipBatch,
    max_episodes: int = 150,
    seed: int = 0,
    agent_options: Mapping[str, Any] | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    on_success: Callable[[int, LiftingAgent], None] | None = None,
) -> VariantResult:
    """Advance one agent of a variant per run of `tips` together, until each succeeds or reaches max_episodes.

    Run i lifts with tips.tips[i]; a run leaves the batch when it succeeds. It computes on torch's current
    threads; `simulate` runs it on one (see `campaign.RUN_SHARDS`), so that the results do not depend on how
    threaded kernels split their sums.
    """
    started = time.perf_counter()
    runs = len(tips)
    agent = kinds.of_variant(variant).create(variant, runs, seed=seed, options=agent_options)
    environment = LiftingEnvironment(tips)
    records = [RunRecord(run=i) for i in range(runs)]
    showcase = ShowcaseRun(run=0)
    run_ids = torch.arange(runs)  # the run behind each row of the agent's batch and the environment's
    histories = tips.histories  # each run's, in run order: shared with the environment's tips as runs leave
    if histories is not None:
        for record, history in zip(records, histories):
            record.tip_changes = history.changes
    finished = 0
    for episode in range(1, max_episodes + 1):
        if len(run_ids) == 0:
            break
        ended = run_episode(environment, agent)
        agent.end_episode()
        _record(episode, ended, run_ids.tolist(), records, showcase)
        success = ended.success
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
            rows = keep.nonzero().squeeze(1)
            agent.select(rows)
            environment.select(rows)
            run_ids = run_ids[keep]
        if len(run_ids) == 0:
            break
        agent.train()
        if showcase.run in run_ids.tolist() and episode in SNAPSHOT_EPISODES:
            row = run_ids.tolist().index(showcase.run)
            showcase.snapshots.append({"episode": episode, "params": agent.snapshot(row)})
    return VariantResult(variant, records, showcase, time.perf_counter() - started)
