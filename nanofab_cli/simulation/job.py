"""The `simulate` job: settings in, one batched simulation per agent variant, results out."""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

from drivers.simulated.corridor import Corridor, builtin_trajectory, load_trajectory
from nanofab_cli.agent import VARIANTS
from nanofab_cli.files import unwritable_reason
from nanofab_cli.simulation.results import episode_statistics, results_document, write_json_atomically
from nanofab_cli.simulation.runner import Progress, VariantResult, simulate_variant


@dataclass(frozen=True)
class SimulateSettings:
    runs: int = 80
    agent: str = "both"
    trajectory: Path | None = None
    tip_strength: float = 1.0
    max_episodes: int = 150
    seed: int = 0

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"--runs must be at least 1, got {self.runs}")
        if self.max_episodes < 1:
            raise ValueError(f"--max-episodes must be at least 1, got {self.max_episodes}")
        if not self.tip_strength > 0:
            raise ValueError(f"--tip-strength must be positive, got {self.tip_strength}")
        if self.agent != "all" and self.agent not in VARIANTS:
            raise ValueError(f"unknown agent {self.agent!r}; choose one of {', '.join(VARIANTS)} or all")

    @property
    def variants(self) -> tuple[str, ...]:
        return VARIANTS if self.agent == "all" else (self.agent,)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["trajectory"] = None if self.trajectory is None else str(self.trajectory)
        return d


def build_corridor(settings: SimulateSettings) -> Corridor:
    """The corridor of the built-in trajectory, or of the user's recorded one."""
    points = builtin_trajectory() if settings.trajectory is None else load_trajectory(settings.trajectory)
    return Corridor(points, settings.tip_strength)


def check_writable(path: Path) -> None:
    """Refuse, before any work, a results path that could not be written at the end."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a directory, not a results file")
    reason = unwritable_reason(path)
    if reason:
        raise ValueError(f"{path}: {reason}")


@dataclass
class SimulationOutcome:
    settings: SimulateSettings
    results: list[VariantResult] = field(default_factory=list)
    wall_time_s: float = 0.0
    saved_agent: bool | None = None

    def table_rows(self) -> list[tuple[str, dict[str, Any], float]]:
        return [(r.variant, episode_statistics([run.n for run in r.runs]), r.wall_time_s) for r in self.results]

    def document(self) -> dict[str, Any]:
        doc = results_document(self.results, self.settings.as_dict())
        doc["wall_time_s"] = round(self.wall_time_s, 3)
        return doc

    def save(self, path: Path) -> None:
        write_json_atomically(path, self.document())


def _variant_in_worker(variant: str, settings: SimulateSettings, corridor: Corridor, queue) -> VariantResult:
    """One variant in a worker process, single-threaded (the other cores run the other variants)."""
    import torch

    torch.set_num_threads(1)
    return simulate_variant(variant, settings.runs, corridor, settings.max_episodes, settings.seed,
                            on_progress=queue.put, threads=1)


def _run_variants_in_parallel(
    settings: SimulateSettings, corridor: Corridor, on_progress: Callable[[Progress], None] | None, workers: int
) -> list[VariantResult]:
    """`--agent all`: the variants are independent, so each core runs one; the results are those of a
    sequential run (every variant is seeded alike), in the order of the variants."""
    import multiprocessing
    import queue as queue_module
    from concurrent.futures import ProcessPoolExecutor, wait

    context = multiprocessing.get_context("spawn")  # no fork of a process that may hold OpenMP threads
    with context.Manager() as manager, ProcessPoolExecutor(workers, mp_context=context) as pool:
        progress = manager.Queue()
        futures = [pool.submit(_variant_in_worker, v, settings, corridor, progress) for v in settings.variants]
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.2)
            while True:
                try:
                    update = progress.get_nowait()
                except queue_module.Empty:
                    break
                if on_progress:
                    on_progress(update)
        return [f.result() for f in futures]


def run(
    settings: SimulateSettings,
    corridor: Corridor,
    on_progress: Callable[[Progress], None] | None = None,
    save_agent_to: Path | None = None,
) -> SimulationOutcome:
    """Every requested variant, each as one batched computation of all its runs, with the same seed.

    With `save_agent_to`, the first run to succeed is written there as a pretrained agent (P-agent).
    """
    from nanofab_cli.simulation.pretrained import FirstSuccess, save_agent

    started = time.perf_counter()
    outcome = SimulationOutcome(settings)
    keeper = FirstSuccess() if save_agent_to is not None else None
    workers = min(len(settings.variants), os.cpu_count() or 1)
    if workers > 1 and keeper is None:
        outcome.results = _run_variants_in_parallel(settings, corridor, on_progress, workers)
    else:
        for variant in settings.variants:
            outcome.results.append(
                simulate_variant(variant, settings.runs, corridor, settings.max_episodes, settings.seed,
                                 on_progress=on_progress, on_success=keeper)
            )
    outcome.wall_time_s = time.perf_counter() - started
    if keeper is not None:
        outcome.saved_agent = save_agent(save_agent_to, keeper, settings.as_dict())
    return outcome
