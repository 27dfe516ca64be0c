"""Benchmark of `nanofab simulate --runs 80` (both) and of one training step for 80 runs and for 1.

    .venv/bin/python bench/simulate_80.py [--runs 80] [--seed 0] [--shards 2] [--skip-simulation]

Runs the same job as the command (its runs in shards, in parallel on the machine's cores) and prints
the wall time, the CPU time of every process and the Fig. 2D statistics, then the median time of one
training step (batch 30, including replay and Dyna sampling) at 80 runs and at 1 run, on one thread.
Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

import torch

from drivers.simulated.tip import SimulatedTip
from nanofab_cli.agent import Agent, AgentConfig, lattice
from nanofab_cli.benchmark import campaign
from nanofab_cli.benchmark.results import episode_statistics


def filled_agent(runs: int, episodes: int = 20, steps: int = 60, seed: int = 0) -> Agent:
    """An agent with `episodes` random-walk episodes of experience per run, ending in ruptures."""
    agent = Agent(AgentConfig(), runs, seed=seed)
    g = torch.Generator().manual_seed(seed)
    for _ in range(episodes):
        position = torch.zeros(runs, 3, dtype=torch.long)
        for t in range(steps):
            action = torch.randint(0, 5, (runs,), generator=g)
            new = position + lattice.ACTION_STEPS[action]
            terminal = torch.full((runs,), t == steps - 1)
            agent.observe(position, action, torch.where(terminal, -1.0, 0.01), new, terminal,
                          torch.ones(runs, dtype=torch.bool))
            position = new
        agent.end_episode()
    return agent


def time_training_step(runs: int, repeats: int = 5) -> float:
    """Median CPU seconds per training step of `train()` (2000 steps after >= 10 episodes), one thread."""
    agent = filled_agent(runs)
    times = []
    for _ in range(repeats):
        started = time.process_time()
        steps = agent.train()
        times.append((time.process_time() - started) / steps)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=80)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--shards", type=int, default=campaign.RUN_SHARDS)
    parser.add_argument("--skip-simulation", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {os.cpu_count()} cores")
    if not args.skip_simulation:
        settings = campaign.SimulateSettings(runs=args.runs, seed=args.seed, shards=args.shards)
        started = time.perf_counter()
        outcome = campaign.run(settings, SimulatedTip())
        wall = time.perf_counter() - started
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = time.process_time() + children.ru_utime + children.ru_stime
        (result,) = outcome.results
        stats = episode_statistics([r.n for r in result.runs])
        print(f"simulate --runs {args.runs} (both, seed {args.seed}, {args.shards} shards): wall time {wall:.1f} s, "
              f"CPU time of all processes {cpu:.1f} s, slowest shard {result.wall_time_s:.1f} s")
        print(f"  successes {stats['successes']}/{stats['runs']}, P(agent failure) "
              f"{stats['agent_failure_probability']:.3f}, median n {stats['median']} "
              f"[{stats['q1']}-{stats['q3']}], min {stats['min']}, max {stats['max']}")
    for runs in (80, 1):
        print(f"one training step, {runs:>2} run(s): {time_training_step(runs) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
