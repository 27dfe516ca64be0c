"""P-agents against R-agents on the simulated microscope by tip class (paper Fig. 3A), through the lift engine.

    .venv/bin/python bench/lift_pretrained_vs_fresh.py [--per-class 20] [--workers 2] [--classes turned,bent]
                                                       [--agent-kind corridor-planner] [--out results.json]
                                                       [--tips 11-19]

For each tip class (`drivers/simulated/tip_classes.py`: turned, mirrored, bent, steep, shallow, weak,
strong, and plain, the built-in tip itself) it draws `--per-class` tips from the class's family, tip i with
the population's stream of seed TIP_SEED and run i (so solvability and redraws are the population's), and
lifts with each tip twice: from the shipped pretrained agent (P, `lift --agent pretrained`) and from random
weights (R, `--agent fresh`), with the same agent seed (i) and microscope seed (1000 + i) for both. Each
experiment lifts one molecule, up to 150 episodes. Two experiments run at a time (`--workers`, one process
and one torch thread each). It prints a line per experiment, then per class and agent: successes, mean n
(a failure counts as 150) and median n [Q1-Q3] of the successes; `--out` also writes every experiment
(its class, agent, tip and n) as JSON. `--per-class 3` is a smoke test of a few minutes. `--agent-kind` picks
the kind of agent (`lift --agent-kind`; the paper's Q-agent by default): its shipped pretrained agent is the P,
a fresh one of that kind the R ($NANOFAB_PRETRAINED points the P elsewhere, as for `lift`). `--tips FROM-TO`
runs only tips FROM..TO (both included) of each class instead of 0..per-class-1, so that a long class can be
measured in parts: tip i is the same tip, with the same seeds, whichever part it is run in (with `--per-class`
as well it is refused: a range already says how many tips).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

from drivers.simulated import tip_classes  # numpy only: torch is imported in the workers

TIP_SEED = 2027
"""The seed of the benchmark's tips: one the pretraining never used (it draws its population tips with small
seeds, 0-20), so that the P-agent meets tips it has not lifted with."""

AGENTS = ("pretrained", "fresh")
FAILURE_N = 150
"""A failure counts as the episode limit (the lift engine's DEFAULT_MAX_EPISODES) in the mean, so that giving up
never looks better than succeeding late."""


def draw(job: tuple[str, int]) -> tuple[str, int, object, dict]:
    """Tip i of a class's family, and its record (factors and redraws)."""
    name, i = job
    drawn = tip_classes.draw_family(name, TIP_SEED, i)
    return name, i, drawn.tip, drawn.record()


def one_experiment(job: tuple[str, int, object, str, str | None]) -> tuple[str, int, str, int | None, float]:
    """One experiment with one tip and one agent of a kind: (class, i, agent, n or None, seconds)."""
    name, i, tip, origin, kind = job
    import torch

    from drivers.factory import SimulatedStation, open_microscope
    from nanofab_cli.episode.detection import Calibration
    from nanofab_cli.episode.engine import Interrupts, LiftEngine, new_experiment
    from nanofab_cli.episode.session import starting_memory
    from nanofab_cli.store import TipStore

    torch.set_num_threads(1)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as root:
        store = TipStore.for_tip(Path(root), "bench")
        memory = starting_memory("bench", origin, i, kind)
        new_experiment(memory)
        with open_microscope(SimulatedStation(tip=tip, seed=1000 + i)) as microscope:
            engine = LiftEngine(microscope, store, memory, Calibration(), operator=None, interrupts=Interrupts())
            summary = engine.run()
    n = summary.episodes if summary.outcome == "success" else None
    return name, i, origin, n, time.perf_counter() - started


def group_figures(ns: list[int | None]) -> dict[str, object]:
    """Experiments, successes, mean n (failures as FAILURE_N), median n and its quartiles over the successes."""
    solved = sorted(n for n in ns if n is not None)
    quartiles = statistics.quantiles(solved, n=4) if len(solved) > 1 else [solved[0]] * 3 if solved else [None] * 3
    return {"experiments": len(ns), "successes": len(solved),
            "mean_n": statistics.mean([FAILURE_N if n is None else n for n in ns]) if ns else None,
            "median_n": statistics.median(solved) if solved else None, "q1": quartiles[0], "q3": quartiles[2]}


def _classes(text: str) -> list[str]:
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in tip_classes.CLASS_NAMES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown tip class {unknown[0] if unknown else text!r}; "
                                         f"the classes are {','.join(tip_classes.CLASS_NAMES)}")
    return names


def _tip_range(text: str) -> range:
    """`FROM-TO` (both included, FROM <= TO, both >= 0) as a range of tip indices."""
    first, sep, last = text.partition("-")
    try:
        span = range(int(first), int(last) + 1) if sep else None
    except ValueError:
        span = None
    if span is None or span.start < 0 or len(span) < 1:
        raise argparse.ArgumentTypeError(f"--tips takes FROM-TO, two tip numbers with FROM <= TO (such as 11-19), "
                                         f"got {text!r}")
    return span


def _kind_names() -> list[str]:
    from nanofab_cli.agent import kinds

    return list(kinds.KINDS)


DEFAULT_PER_CLASS = 20


def tip_numbers_of(per_class: int | None, tips: range | None) -> range:
    """The tip numbers to run in each class: 0..per_class-1, or the range of --tips; both at once is refused
    (a range of tips already says how many there are)."""
    if per_class is not None and tips is not None:
        raise ValueError(f"give --per-class or --tips, not both (--tips {tips.start}-{tips.stop - 1} runs "
                         f"{len(tips)} tips of each class)")
    if tips is not None:
        return tips
    per_class = DEFAULT_PER_CLASS if per_class is None else per_class
    if per_class < 1:
        raise ValueError(f"--per-class must be at least 1, found {per_class}")
    return range(per_class)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-class", type=int, default=None,
                        help=f"experiments per class and agent (default {DEFAULT_PER_CLASS}; not with --tips)")
    parser.add_argument("--workers", type=int, default=2, help="experiments at a time, one process each (default 2)")
    parser.add_argument("--classes", type=_classes, default=list(tip_classes.CLASS_NAMES),
                        help=f"comma-separated tip classes (default all: {','.join(tip_classes.CLASS_NAMES)})")
    parser.add_argument("--agent-kind", choices=_kind_names(), default=None,
                        help="the kind of agent, as lift --agent-kind (default: the paper's Q-agent)")
    parser.add_argument("--out", type=Path, help="also write every experiment as JSON to this file")
    parser.add_argument("--tips", type=_tip_range, default=None, metavar="FROM-TO",
                        help="only tips FROM..TO of each class, both included (default 0..per-class-1)")
    args = parser.parse_args()
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    try:
        tip_numbers = tip_numbers_of(args.per_class, args.tips)
    except ValueError as exc:
        parser.error(str(exc))

    started = time.perf_counter()
    with Pool(args.workers) as pool:
        tips = {(name, i): (tip, record) for name, i, tip, record in
                pool.imap(draw, [(name, i) for name in args.classes for i in tip_numbers])}
        print(f"{len(tips)} tips drawn (seed {TIP_SEED}) in {time.perf_counter() - started:.0f} s", flush=True)
        jobs = [(name, i, tips[(name, i)][0], origin, args.agent_kind) for name, i in tips for origin in AGENTS]
        ns: dict[tuple[str, int, str], int | None] = {}
        for name, i, origin, n, seconds in pool.imap_unordered(one_experiment, jobs):
            ns[(name, i, origin)] = n
            print(f"  {name:<9} tip {i:>2} ({tips[(name, i)][0].describe()}) {origin:<10}: n = {n} ({seconds:.0f} s)",
                  flush=True)
    wall = time.perf_counter() - started
    print(f"{len(jobs)} experiments in {wall:.0f} s on {args.workers} workers")

    rows = []
    print(f"{'tip class':<10} {'agent':<11} {'successes':>9} {'mean n':>7} {'median n [Q1-Q3]':>18}")
    for name in args.classes:
        for origin in AGENTS:
            figures = group_figures([ns[(name, i, origin)] for i in tip_numbers])
            rows.append({"tip_class": name, "agent": origin, **figures})
            median = ("-" if figures["median_n"] is None
                      else f"{figures['median_n']:g} [{figures['q1']:g}-{figures['q3']:g}]")
            print(f"{name:<10} {origin:<11} {figures['successes']:>4}/{figures['experiments']:<4} "
                  f"{figures['mean_n']:>7.1f} {median:>18}")
    if args.out:
        experiments = [{"tip_class": name, "tip": i, "agent": origin, "n": ns[(name, i, origin)],
                        "factors": tips[(name, i)][1]} for name, i in tips for origin in AGENTS]
        args.out.write_text(json.dumps({"tip_seed": TIP_SEED, "per_class": len(tip_numbers),
                                        "tips": [tip_numbers.start, tip_numbers.stop - 1], "wall_time_s": wall,
                                        "agent_kind": args.agent_kind,
                                        "thresholds": tip_classes.describe_thresholds(), "rows": rows,
                                        "experiments": experiments}, indent=1))
        print(f"written to {args.out}")


if __name__ == "__main__":
    main()
