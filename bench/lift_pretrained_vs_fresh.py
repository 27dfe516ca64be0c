"""P-agents against R-agents on the simulated microscope (paper Fig. 3A), through the lift engine.

    .venv/bin/python bench/lift_pretrained_vs_fresh.py [--experiments 20] [--workers 2]

For each tip (the pretrained agent's own corridor, tip strengths 0.8 and 1.2, and the trajectory
turned by 20 degrees) it runs seeded experiments (one molecule each, up to 150 episodes) from the
shipped pretrained agent (P) and from random weights (R), and prints episodes to success per group.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

TIPS = {
    "own corridor": (0.0, 1.0),
    "tip strength 0.8": (0.0, 0.8),
    "tip strength 1.2": (0.0, 1.2),
    "turned 20 deg": (20.0, 1.0),
}


def one_experiment(job: tuple[str, str, int]) -> tuple[str, str, int, int | None, float]:
    tip_name, origin, seed = job
    import torch

    from drivers.factory import SimulatedStation, open_microscope
    from drivers.simulated.corridor import builtin_trajectory, rotate_about_z
    from drivers.simulated.tip import SimulatedTip
    from nanofab_cli.episode.detection import Calibration
    from nanofab_cli.episode.engine import Interrupts, LiftEngine, new_experiment
    from nanofab_cli.episode.session import starting_memory
    from nanofab_cli.store import TipStore

    torch.set_num_threads(1)
    degrees, strength = TIPS[tip_name]
    trajectory = rotate_about_z(builtin_trajectory(), degrees) if degrees else None
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as root:
        store = TipStore.for_tip(Path(root), "bench")
        memory = starting_memory("bench", origin, seed)
        new_experiment(memory)
        station = SimulatedStation(tip=SimulatedTip(trajectory, strength), seed=1000 + seed)
        with open_microscope(station) as microscope:
            engine = LiftEngine(microscope, store, memory, Calibration(), operator=None, interrupts=Interrupts())
            summary = engine.run()
    n = summary.episodes if summary.outcome == "success" else None
    return tip_name, origin, seed, n, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--experiments", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(tip, origin, seed) for tip in TIPS for origin in ("pretrained", "fresh") for seed in range(args.experiments)]
    started = time.perf_counter()
    results: dict[tuple[str, str], list[int | None]] = {}
    with Pool(args.workers) as pool:
        for tip, origin, seed, n, seconds in pool.imap_unordered(one_experiment, jobs):
            results.setdefault((tip, origin), []).append(n)
            print(f"  {tip:<18} {origin:<11} seed {seed:>3}: n = {n} ({seconds:.0f} s)", flush=True)
    print(f"{len(jobs)} experiments in {time.perf_counter() - started:.0f} s")
    print(f"{'tip':<18} {'agent':<11} {'experiments':>11} {'failures':>8} {'mean n':>7} {'median n':>8} {'Q1-Q3':>9}")
    for tip in TIPS:
        for origin in ("pretrained", "fresh"):
            ns = results[(tip, origin)]
            solved = sorted(n for n in ns if n is not None)
            failures = len(ns) - len(solved)
            # Failures count as 150 in the mean, so that giving up never looks better than succeeding late.
            mean = statistics.mean([n if n is not None else 150 for n in ns])
            q = statistics.quantiles(solved, n=4) if len(solved) > 1 else [float("nan")] * 3
            print(f"{tip:<18} {origin:<11} {len(ns):>11} {failures:>8} {mean:>7.1f} "
                  f"{statistics.median(solved) if solved else float('nan'):>8.1f} {q[0]:>4.0f}-{q[2]:<4.0f}")


if __name__ == "__main__":
    main()
