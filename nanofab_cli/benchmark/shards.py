"""Shards: a variant's runs split into independent batched computations, each a pure task for an executor.

A `Shard` says which runs of a variant it covers and which random stream they draw from. A `ShardTask`
is everything one shard needs, frozen and picklable: the variant, its runs, its seed, the settings that
reach the agents and the tips' descriptions (one for every run, or one per run, and how they change). `run_shard(task)` computes it, a pure function of the task
(only the wall time it reports differs between two calls), so that any executor may run it anywhere:
`InProcess` runs the tasks one after another in this process, `pool.LocalPool` on this machine's
worker processes, and a sweep could hand the same tasks to another executor. `merge` puts the shards of
a variant back together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

from drivers.simulated.nonstationary import Nonstationarity
from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import kinds
from nanofab_cli.agent.interface import LiftingAgent
from nanofab_cli.benchmark.runner import Progress, VariantResult, simulate_variant


@dataclass(frozen=True)
class Shard:
    """Every `count`-th run of one variant, from run `index` on, with its own random stream."""

    variant: str
    index: int
    count: int

    def run_ids(self, runs: int) -> list[int]:
        return list(range(self.index, runs, self.count))

    def seed(self, seed: int) -> int:
        """The shard's seed; one shard keeps the user's seed itself."""
        if self.count == 1:
            return seed
        import numpy as np

        state = np.random.SeedSequence([seed % 2**63, self.index, self.count]).generate_state(1, np.uint64)
        return int(state[0] >> np.uint64(1))


@dataclass(frozen=True)
class ShardTask:
    """One shard's computation as data: the same task gives the same runs, wherever it is computed."""

    variant: str
    runs: tuple[int, ...]
    """The (global) numbers of the runs it covers; its records carry them."""
    seed: int
    """The seed of the shard's random stream (`Shard.seed`)."""
    max_episodes: int
    agent_settings: tuple[tuple[str, Any], ...]
    """The campaign's settings that agents may take, as (name, value) pairs (`SimulateSettings.agent_settings`;
    a value None is not given); each kind takes its own (`AgentKind.options_of`)."""
    tip: SimulatedTip | tuple[SimulatedTip, ...]
    """The tip every run of the shard lifts with, or each run's own tip, in the order of `runs`."""
    nonstationarity: Nonstationarity | None = None
    """How the runs' tips change and drift (each run's stream of the campaign's seed and its number); None: never."""

    def agent_options(self) -> dict[str, Any]:
        """The settings of the task that are options of its agents' kind (passed on to the kind, which knows them)."""
        return kinds.of_variant(self.variant).options_of(dict(self.agent_settings))

    def tips(self) -> TipBatch:
        """The tip of each of the shard's runs, in the order of `runs`."""
        tips = (self.tip,) * len(self.runs) if isinstance(self.tip, SimulatedTip) else tuple(self.tip)
        if len(tips) != len(self.runs):
            raise ValueError(f"{len(tips)} tips for {len(self.runs)} runs")
        if self.nonstationarity is not None:
            return TipBatch.changing(tips, self.runs, self.nonstationarity)
        return TipBatch(tips)


def run_shard(task: ShardTask, on_progress: Callable[[Progress], None] | None = None,
              on_success: Callable[[int, LiftingAgent], None] | None = None) -> VariantResult:
    """Compute one shard, single-threaded; its records carry the global run numbers (`on_success` gets them too)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        runs = task.runs
        success = None if on_success is None else (lambda row, agent: on_success(runs[row], agent))
        result = simulate_variant(task.variant, task.tips(), task.max_episodes, task.seed,
                                  agent_options=task.agent_options(),
                                  on_progress=on_progress, on_success=success)
    finally:
        torch.set_num_threads(threads)
    for record in result.runs:
        record.run = runs[record.run]
    result.showcase.run = runs[result.showcase.run]
    return result


def merge(variant: str, parts: Sequence[VariantResult]) -> VariantResult:
    """The shards of one variant as one result: runs in order, the showcase of run 0."""
    runs = sorted((record for part in parts for record in part.runs), key=lambda record: record.run)
    showcase = next(part.showcase for part in parts if part.showcase.run == 0)
    return VariantResult(variant, runs, showcase, max(part.wall_time_s for part in parts))


class Executor(Protocol):
    """Something that computes shard tasks: their results in the order of the tasks.

    Progress is reported as `on_progress(number, progress)`, `number` the task's place in `tasks`.
    """

    def run(self, tasks: Sequence[ShardTask], on_progress: Callable[[int, Progress], None]) -> list[VariantResult]:
        ...


class InProcess:
    """The shard tasks one after another in this process; the only executor that can hand out the agents.

    With `on_success`, each run's agent is given to it as the run succeeds (for `--save-agent`).
    """

    def __init__(self, on_success: Callable[[int, LiftingAgent], None] | None = None):
        self.on_success = on_success

    def run(self, tasks: Sequence[ShardTask], on_progress: Callable[[int, Progress], None]) -> list[VariantResult]:
        """Every task, in order, with its progress as it goes."""
        return [run_shard(task, on_progress=lambda p, number=number: on_progress(number, p), on_success=self.on_success)
                for number, task in enumerate(tasks)]
