"""How many simulated runs the machine's memory can hold, so that `simulate --runs` is bounded before any work.

The estimate follows the per-run tensors of the agent (`agent/network.py`, `agent/replay.py`,
`agent/dyna.py`) for the longest runs the settings allow, plus what a worker process costs and what
the results of every run take in the parent. It errs on the high side: a run that reaches the
episode limit with every episode at its longest is the worst case, and that is what is planned for.
Measured (peak RSS of one process, `both`, one shard): 20 and 140 runs over 60 episodes at tip
strength 0.6 (most runs fail) took 276 and 495 MB, 1.8 MB per run, where 3.6 MB are estimated.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from drivers.task import SUCCESS_Z_INDEX
from nanofab_cli.agent import AgentConfig, variant_config
from nanofab_cli.agent.network import N_PARAMS

FLOAT_BYTES = 4
TRANSITION_BYTES = 10 * FLOAT_BYTES
"""A packed transition (s, a, r, s', terminal: 9 floats) and its priority."""
INITIAL_CAPACITY = 256
"""Transitions an `Experience` holds before it first doubles."""
TRAINING_BYTES_PER_TRANSITION = 140
"""While training: the sampler's copy of the transitions in Å (36 B), their cumulative priorities (4 B) and the
environment model's lattice keys of visited, rupture and success positions (int64, a few copies while sorted)."""
MODEL_SAMPLE_BYTES = 256
"""One environment-model sample while a chunk of them is drawn (positions, walks and keys as int64, packed rows);
measured: 400 runs of `both` over 10 episodes peaked at 820 MB, 50 runs at 325 MB, i.e. 1.4 MB per run
for 200 x 27 samples."""
RECORD_BYTES_PER_EPISODE = 400
"""A run's record in the parent, per episode: its length, rupture position and episode as Python objects."""
RECORD_BYTES_PER_RUN = 40_000
"""A run's success trajectory (up to 141 positions as Python lists) and its share of the results document."""
PROCESS_BYTES = 300 * 2**20
"""A worker process with torch loaded (measured: ~255 MB)."""


def bytes_per_run(config: AgentConfig, max_episodes: int) -> int:
    """Peak memory of one run in its shard: network, optimizer, experience and one training chunk's samples."""
    network = 5 * N_PARAMS * FLOAT_BYTES  # live and target weights, Adam's two moments, the gradient
    transitions = max_episodes * SUCCESS_Z_INDEX  # every action climbs 0.1 Å: an episode ends at 14 Å at the latest
    capacity = INITIAL_CAPACITY * 2 ** max(0, math.ceil(math.log2(max(transitions, 1) / INITIAL_CAPACITY)))
    experience = capacity * TRANSITION_BYTES * 3 // 2  # while doubling, the old buffer and the new one
    training = transitions * TRAINING_BYTES_PER_TRANSITION
    model = config.target_update_period * config.model_per_batch * MODEL_SAMPLE_BYTES
    return network + experience + training + model


def record_bytes_per_run(max_episodes: int) -> int:
    """What one run's results take in the parent process until the results are written."""
    return max_episodes * RECORD_BYTES_PER_EPISODE + RECORD_BYTES_PER_RUN


@dataclass(frozen=True)
class Plan:
    """How a simulation's runs are laid out in memory."""

    runs: int
    variants: tuple[str, ...]
    max_episodes: int
    shards: int
    bounded_target: bool = True
    cores: int = os.cpu_count() or 1

    def peak_bytes(self) -> int:
        """The memory the simulation may need at its peak, on this machine's cores."""
        count = min(self.shards, self.runs)
        shards_in_all = count * len(self.variants)
        workers = min(shards_in_all, self.cores)
        processes = workers if workers > 1 else 0  # the parent is running already: its memory is not available
        per_shard = -(-self.runs // count)
        base = AgentConfig(bounded_target=self.bounded_target)
        per_run = max(bytes_per_run(variant_config(v, base), self.max_episodes) for v in self.variants)
        return (processes * PROCESS_BYTES + workers * per_shard * per_run
                + self.runs * len(self.variants) * record_bytes_per_run(self.max_episodes))

    def largest_runs(self, available: int) -> int:
        """The most runs whose peak fits into `available` bytes (0 if not even one does)."""
        low, high = 0, 1
        while Plan(high, self.variants, self.max_episodes, self.shards, self.bounded_target, self.cores).peak_bytes() <= available:
            low, high = high, high * 2
        while high - low > 1:
            middle = (low + high) // 2
            fits = Plan(middle, self.variants, self.max_episodes, self.shards, self.bounded_target, self.cores)
            low, high = (middle, high) if fits.peak_bytes() <= available else (low, middle)
        return low


def available_memory_bytes() -> int | None:
    """Memory the simulation can take: MemAvailable, within the cgroup's limit if there is one; None if unknown."""
    available = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                available = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if available is None:
        try:
            available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (AttributeError, ValueError, OSError):
            return None
    try:  # a container's limit (cgroup v2), less what the cgroup already uses
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            available = min(available, max(int(limit) - used, 0))
    except (OSError, ValueError):
        pass
    return available


def gigabytes(size: int) -> str:
    if size >= 2**40:
        return f"{size / 2**40:,.0f} TB"
    return f"{size / 2**30:.3g} GB" if size >= 2**30 else f"{size / 2**20:.3g} MB"


def runs_problem(plan: Plan, available: int | None = None) -> str | None:
    """Why the runs do not fit into the machine's memory (None if they do, or if the memory cannot be told)."""
    available = available_memory_bytes() if available is None else available
    if available is None:
        return None
    needed = plan.peak_bytes()
    if needed <= available:
        return None
    most = plan.largest_runs(available)
    return (f"--runs {plan.runs} may need {gigabytes(needed)} of memory, and {gigabytes(available)} are available: "
            f"at most {most} runs fit with --max-episodes {plan.max_episodes} and --shards {plan.shards} "
            f"(about {gigabytes(bytes_per_run(AgentConfig(), plan.max_episodes))} per run of a worker); "
            "run fewer runs, or several simulations one after another")
