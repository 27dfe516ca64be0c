"""How many simulated runs the machine's memory can hold, so that `simulate --runs` is bounded before any work.

A run's agent is estimated by its kind (`agent/kinds.py`, `AgentKind.bytes_per_run`: the Q-agent's in
`agent/q_memory.py`) for the longest runs the settings allow; to it come what a worker process costs and
what the results of every run take in the parent. It errs on the high side: a run that reaches the
episode limit with every episode at its longest is the worst case, and that is what is planned for.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from nanofab_cli.agent import kinds

RECORD_BYTES_PER_EPISODE = 400
"""A run's record in the parent, per episode: its length, rupture position and episode as Python objects."""
RECORD_BYTES_PER_RUN = 40_000
"""A run's success trajectory (up to 141 positions as Python lists) and its share of the results document."""
PROCESS_BYTES = 300 * 2**20
"""A worker process with torch loaded (measured: ~255 MB)."""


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
    agent_settings: tuple[tuple[str, Any], ...] = ()
    """The simulation's settings that agents may take (`SimulateSettings.agent_settings`); each kind its own."""
    cores: int = os.cpu_count() or 1

    def peak_bytes(self) -> int:
        """The memory the simulation may need at its peak, on this machine's cores."""
        count = min(self.shards, self.runs)
        shards_in_all = count * len(self.variants)
        workers = min(shards_in_all, self.cores)
        processes = workers if workers > 1 else 0  # the parent is running already: its memory is not available
        per_shard = -(-self.runs // count)
        per_run = max(self.bytes_per_run(v) for v in self.variants)
        return (processes * PROCESS_BYTES + workers * per_shard * per_run
                + self.runs * len(self.variants) * record_bytes_per_run(self.max_episodes))

    def bytes_per_run(self, variant: str) -> int:
        """One run of `variant` in its shard, as its kind estimates it with the settings this plan gives it."""
        kind = kinds.of_variant(variant)
        return kind.bytes_per_run(variant, self.max_episodes, kind.options_of(dict(self.agent_settings)))

    def largest_runs(self, available: int) -> int:
        """The most runs whose peak fits into `available` bytes (0 if not even one does)."""
        low, high = 0, 1
        while replace(self, runs=high).peak_bytes() <= available:
            low, high = high, high * 2
        while high - low > 1:
            middle = (low + high) // 2
            fits = replace(self, runs=middle)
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
            f"(about {gigabytes(max(plan.bytes_per_run(v) for v in plan.variants))} per run of a worker); "
            "run fewer runs, or several simulations one after another")
