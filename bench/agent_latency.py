"""Latency of one agent (a microscope's batch of one): choosing an action, and training between episodes.

    .venv/bin/python bench/agent_latency.py [--corridor-labels]

Targets (issue 3): an action in under 1 ms; training between two episodes (2,000 steps) under 2 s.
`--corridor-labels`: the environment model labelled by the corridor planner's belief as well
(AgentConfig.corridor_labels), which draws that belief before each training.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import torch

from simulate_80 import filled_agent  # bench/ is on the path when run as a script


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corridor-labels", action="store_true", help="the model labelled by the planner's belief too")
    args = parser.parse_args()
    torch.set_num_threads(1)  # as `lift` runs
    agent = filled_agent(1, episodes=20)
    if args.corridor_labels:
        agent.config = replace(agent.config, corridor_labels=True)
    position = torch.zeros(1, 3, dtype=torch.long)
    for _ in range(100):
        agent.act(position)
    times = []
    for _ in range(2000):
        started = time.perf_counter()
        agent.act(position)
        times.append(time.perf_counter() - started)
    times.sort()
    print(f"choose an action: median {statistics.median(times) * 1e3:.3f} ms, p99 {times[int(0.99 * len(times))] * 1e3:.3f} ms")
    trains, cpu = [], []
    for _ in range(5):
        started, started_cpu = time.perf_counter(), time.process_time()
        steps = agent.train()
        trains.append(time.perf_counter() - started)
        cpu.append(time.process_time() - started_cpu)
    print(f"train between episodes ({steps} steps): median {statistics.median(trains):.2f} s wall, "
          f"{statistics.median(cpu):.2f} s CPU (wall > CPU means other processes shared the cores)")


if __name__ == "__main__":
    main()
