"""Benchmark of `nanofab simulate --runs 80` (both) and of one training step for 80 runs and for 1.

    .venv/bin/python bench/simulate_80.py [--runs 80] [--seed 0] [--skip-simulation]

Prints the wall time and the Fig. 2D table, then the median time of one training step (batch 30,
including replay and Dyna sampling) at 80 runs and at 1 run. Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from drivers.simulated.corridor import Corridor
from nanofab_cli.agent import Agent, AgentConfig, lattice
from nanofab_cli.simulation.results import episode_statistics
from nanofab_cli.simulation.runner import simulate_variant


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
    """Median seconds per training step of `train()` (2000 steps after >= 10 episodes)."""
    agent = filled_agent(runs)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        steps = agent.train()
        times.append((time.perf_counter() - started) / steps)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=80)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-simulation", action="store_true")
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    if not args.skip_simulation:
        started, started_cpu = time.perf_counter(), time.process_time()
        result = simulate_variant("both", args.runs, Corridor.builtin(), seed=args.seed)
        wall, cpu = time.perf_counter() - started, time.process_time() - started_cpu
        stats = episode_statistics([r.n for r in result.runs])
        print(f"simulate --runs {args.runs} (both, seed {args.seed}): wall time {wall:.1f} s, CPU time {cpu:.1f} s "
              f"(CPU > wall: both cores used; wall > CPU: the cores were shared with other work)")
        print(f"  successes {stats['successes']}/{stats['runs']}, P(agent failure) "
              f"{stats['agent_failure_probability']:.3f}, median n {stats['median']} "
              f"[{stats['q1']}-{stats['q3']}], min {stats['min']}, max {stats['max']}")
    for runs in (80, 1):
        print(f"one training step, {runs:>2} run(s): {time_training_step(runs) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
