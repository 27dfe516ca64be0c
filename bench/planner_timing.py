"""How long the corridor planner takes to act and to get ready for the next episode, against the paper's Q-agent.

    .venv/bin/python bench/planner_timing.py [--episodes 30] [--runs 1,80]

For each batch size of `--runs` (1: one microscope), a planner and a `both` Q-agent lift on the built-in tip
for `--episodes` episodes through the batched simulator (no run leaves the batch: a success counts as an
episode like any other). It prints, per agent and batch, the median and largest time of one `act` (all runs at once; the very first,
which plans from the prior, left out), the
median and largest time of the work between two episodes (`train`: for the planner, the belief filtered, a
corridor drawn and the plan made; for the Q-agent, its gradient steps), and that work per episode at the last episodes, when
the evidence or the replay is largest. One torch thread, as `simulate` computes.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import kinds
from nanofab_cli.benchmark.environment import LiftingEnvironment


def measure(variant: str, runs: int, episodes: int, seed: int = 0) -> dict[str, float]:
    agent = kinds.of_variant(variant).create(variant, runs, seed=seed)
    environment = LiftingEnvironment(TipBatch.of(SimulatedTip(), runs))
    acts, trains = [], []
    for _ in range(episodes):
        position = environment.reset()
        while bool(environment.in_episode.any()):
            started = time.perf_counter()
            action = agent.act(position)
            acts.append(time.perf_counter() - started)
            step = environment.step(action)
            agent.observe(position, action, step.reward, step.position, step.terminal, step.moved)
            position = step.position
        agent.end_episode()
        started = time.perf_counter()
        agent.train()
        trains.append(time.perf_counter() - started)
    last = trains[-5:]
    return {"act_ms": 1e3 * statistics.median(acts), "act_max_ms": 1e3 * max(acts[1:]), "train_median_s": statistics.median(trains),
            "train_max_s": max(trains), "train_last5_s": statistics.mean(last)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--runs", default="1,80", help="comma-separated batch sizes (default 1,80)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{'agent':<6} {'runs':>5} {'act (ms)':>9} {'max':>7} {'between episodes: median':>25} {'max':>7} {'last 5':>8}")
    for runs in [int(r) for r in args.runs.split(",")]:
        for variant in ("plan", "both"):
            m = measure(variant, runs, args.episodes)
            print(f"{variant:<6} {runs:>5} {m['act_ms']:>9.3f} {m['act_max_ms']:>7.2f} {m['train_median_s']:>23.3f} s "
                  f"{m['train_max_s']:>6.3f} s {m['train_last5_s']:>6.3f} s", flush=True)


if __name__ == "__main__":
    main()
